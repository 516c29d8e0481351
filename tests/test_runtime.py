"""The training run's process settings: the deferred torch._dynamo import of its start-up, and the optional
modules recorded as absent."""

import importlib.util
import subprocess
import sys
import textwrap

import pytest

from training import ROOT, compose_config, train_command


def run_fresh(code: str) -> subprocess.CompletedProcess:
    """``code`` in a new interpreter (this one has imported torch._dynamo long ago)."""
    return subprocess.run([sys.executable, "-c", textwrap.dedent(code)], cwd=ROOT, capture_output=True, text=True, timeout=300)


@pytest.mark.slow  # a fresh interpreter that imports torch._dynamo and compiles
def test_the_trainers_import_without_torch_dynamo_and_torch_compile_works_after():
    result = run_fresh("""
        import sys, types
        import torch
        from torchrl_delight.study.trainers.runtime import deferred_torch_dynamo
        with deferred_torch_dynamo():
            from torchrl_delight.study.trainers import dqn, pg, ppo
        assert "torch._dynamo" not in sys.modules, "the real torch._dynamo was imported"
        assert "_dynamo" not in torch.__dict__
        with deferred_torch_dynamo():  # probing the module inside the block finds its spec without importing it
            import importlib.util
            assert importlib.util.find_spec("torch._dynamo").name == "torch._dynamo"
        assert "torch._dynamo" not in sys.modules
        # After the block the real module is imported on first use, and compiling works.
        assert torch._dynamo.config.inline_inbuilt_nn_modules is not None
        assert type(sys.modules["torch._dynamo"]) is types.ModuleType
        double = torch.compile(lambda x: x * 2, backend="eager")
        assert double(torch.ones(2)).tolist() == [2.0, 2.0]
        print("ok")
    """)
    assert result.returncode == 0, result.stderr
    assert result.stdout.strip() == "ok"


@pytest.mark.slow  # a fresh interpreter that imports torch._dynamo
def test_inside_the_block_the_stand_in_passes_functions_through_and_reads_the_rest_from_the_real_module():
    result = run_fresh("""
        import sys
        import torch
        from torchrl_delight.study.trainers.runtime import deferred_torch_dynamo

        def f(x):
            return x + 1

        with deferred_torch_dynamo():
            assert torch._dynamo.disable(f) is f and torch._dynamo.disable(recursive=False)(f) is f
            assert torch.compiler.assume_constant_result(f) is f
            assert type(sys.modules["torch._dynamo"]).__name__ == "_DeferredDynamo"  # the real one is not imported yet
            assert torch._dynamo.is_compiling() is False  # anything else: the real module's
            assert sys.modules["torch._dynamo"].disable(f) is not f  # ... which is now imported
        print("ok")
    """)
    assert result.returncode == 0, result.stderr
    assert result.stdout.strip() == "ok"


@pytest.mark.slow  # a fresh interpreter that imports torch
def test_a_submodule_import_inside_the_block_is_refused_in_one_line():
    result = run_fresh("""
        from torchrl_delight.study.trainers.runtime import deferred_torch_dynamo
        with deferred_torch_dynamo():
            import torch._dynamo.config
    """)
    assert result.returncode != 0
    assert "ImportError: torch._dynamo's submodules cannot be imported inside deferred_torch_dynamo()" in result.stderr


def test_the_block_does_nothing_where_torch_dynamo_is_already_imported():
    import torch
    import torch._dynamo

    from torchrl_delight.study.trainers.runtime import deferred_torch_dynamo

    real = sys.modules["torch._dynamo"]
    with deferred_torch_dynamo():
        assert sys.modules["torch._dynamo"] is real and torch._dynamo is real
    assert sys.modules["torch._dynamo"] is real


@pytest.mark.slow  # python train.py, with every import timed
def test_a_training_run_never_imports_torch_dynamo(tmp_path, monkeypatch):
    # One process trains a DQN run, then a policy-gradient one (a sweep of two jobs): neither imports it.
    monkeypatch.setenv("PYTHONPROFILEIMPORTTIME", "1")  # python -X importtime: every import's time on stderr
    result = train_command("-m", "method=delight_dqn,dpg", "episodes=3", "progress=false", f"hydra.sweep.dir={tmp_path}",
                           "hydra.sweep.subdir=${method.name}", timeout=300)
    assert result.returncode == 0, result.stderr
    assert (tmp_path / "delight_dqn" / "summary.json").exists() and (tmp_path / "dpg" / "summary.json").exists()
    imported = {line.rsplit("|", 1)[-1].strip() for line in result.stderr.splitlines() if line.startswith("import time:")}
    assert {"tensordict", "torchrl"} <= imported
    assert "torch._dynamo" not in imported


def test_inside_the_block_an_absent_module_is_found_absent_at_once_and_still_refused_and_after_it_is_as_before():
    from torchrl_delight.study.trainers.runtime import absent_modules_recorded

    absent, installed = "torchrl_delight_test_no_such_module", "tabnanny"  # tabnanny: stdlib, imported by nothing here
    assert absent not in sys.modules and installed not in sys.modules
    with absent_modules_recorded([absent, installed]) as recorded:
        assert recorded == [absent]
        assert sys.modules[absent] is None and installed not in sys.modules
        assert importlib.util.find_spec(absent) is None
        with pytest.raises(ModuleNotFoundError):
            __import__(absent)
    assert absent not in sys.modules and installed not in sys.modules


def test_a_training_loop_runs_with_pandas_recorded_as_absent_where_it_is_not_installed(tmp_path, monkeypatch):
    # TensorDict asks for pandas on each TensorDictModule output (trainers.runtime says why this matters).
    from torchrl_delight.study import app

    installed = "pandas" in sys.modules or importlib.util.find_spec("pandas") is not None
    seen = []

    def train(cfgs, run_dirs, boards):
        seen.append(sys.modules.get("pandas", "unrecorded"))
        return [{"episodes": 0} for _ in cfgs]

    monkeypatch.setattr(app, "_trainer", lambda family: train)
    monkeypatch.setattr(app, "_report", lambda summary, run_dir: None)
    app._train_todo([compose_config(["episodes=2"])], [tmp_path], ["new"], [0], {})
    assert (seen[0] is None) is not installed
    assert sys.modules.get("pandas", "unrecorded") == "unrecorded" or installed  # put back after the loop
