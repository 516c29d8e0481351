"""The actors' backends (study/actors/backends.py): inline and process give the same batches for
the same seed and pushes; an actor's policy changes only when it is pushed weights, and each
frame carries the learner version of the weights that acted; asynchronous collection records
the version it acted with; Ray runs the same batches."""

import functools
import json

import pytest
import torch
from tensordict import TensorDict
from tensordict.nn import TensorDictModule
from torch import nn
from torchrl.envs import GymEnv
from torchrl.modules import ProbabilisticActor

from torchrl_delight.study.actors import make_actors

CARTPOLE = functools.partial(GymEnv, "CartPole-v1", categorical_action_encoding=True)
KEYS = ["observation", "action", "action_log_prob", "policy_version", "actor", ("next", "observation"),
        ("next", "reward"), ("next", "done")]


def small_policy() -> ProbabilisticActor:
    torch.manual_seed(0)
    logits = TensorDictModule(nn.Sequential(nn.Linear(4, 16), nn.Tanh(), nn.Linear(16, 2)), ["observation"], ["logits"])
    return ProbabilisticActor(logits, in_keys=["logits"], out_keys=["action"],
                              distribution_class=torch.distributions.Categorical, return_log_prob=True)


def weight_versions(policy, n: int) -> list:
    """n versions of the policy's weights, each a perturbation of the last (version 0: its own)."""
    generator = torch.Generator().manual_seed(1)
    versions = [TensorDict.from_module(policy).detach().clone()]
    for _ in range(1, n):
        versions.append(versions[-1].apply(lambda t: t + 0.5 * torch.randn(t.shape, generator=generator)))
    return versions


def log_prob(policy, weights, batch) -> torch.Tensor:
    """log pi(a|s) of the batch's actions under ``weights``, recomputed here."""
    with weights.to_module(policy):
        return policy.get_dist(batch.select("observation")).log_prob(batch["action"])


def assert_acted_with_recorded_versions(policy, versions, batch):
    """Each frame's behaviour log-prob is that of the weights its ``policy_version`` names."""
    flat = batch.reshape(-1)
    for version in flat["policy_version"].unique().tolist():
        frames = flat[flat["policy_version"] == version]
        torch.testing.assert_close(frames["action_log_prob"], log_prob(policy, versions[version], frames), rtol=0, atol=1e-5)


LAGS = (0, 2)  # actor i acts with the weights of learner version v - LAGS[i]


def run_pattern(backend: str, batches: int = 5, **kwargs):
    """Collect ``batches`` batches of 2 actors, pushing actor i the weights of version v - LAGS[i]
    before batch v; the learner's own parameters change in place after the actors are made."""
    policy = small_policy()
    versions = weight_versions(policy, batches)
    out = []
    with make_actors(backend, CARTPOLE, policy, actors=2, frames_per_batch=16, seed=7, **kwargs) as actors:
        with torch.no_grad():
            for p in policy.parameters():
                p.add_(1.0)  # the learner moves on: no actor may see it
        for v in range(batches):
            for i, lag in enumerate(LAGS):
                if v - lag > 0:
                    actors.push(versions[v - lag], v - lag, actor=i)
            out.append(actors.collect())
    return policy, versions, out


def expected_versions(batches: int) -> list:
    return [[max(v - lag, 0) for lag in LAGS] for v in range(batches)]


def test_inline_actors_act_with_the_pushed_versions_only_and_are_deterministic():
    policy, versions, batches = run_pattern("inline")
    assert [b["policy_version"][:, 0].tolist() for b in batches] == expected_versions(5)
    for batch in batches:
        assert batch.batch_size == torch.Size([2, 16])
        assert (batch["policy_version"] == batch["policy_version"][:, :1]).all()
        assert batch["actor"].tolist() == [[0] * 16, [1] * 16]
        assert_acted_with_recorded_versions(policy, versions, batch)
    _, _, again = run_pattern("inline")
    for a, b in zip(batches, again):
        for key in KEYS:
            assert torch.equal(a[key], b[key]), key
    # Actors 0 and 1 draw different streams (their environments and sampling seeds differ).
    assert not torch.equal(batches[0][0]["observation"], batches[0][1]["observation"])


def test_an_actor_keeps_its_own_copy_of_the_weights():
    policy = small_policy()
    weights = TensorDict.from_module(policy).detach().clone()
    pushed = weights.apply(lambda t: t + 1.0)
    with make_actors("inline", CARTPOLE, policy, actors=1, frames_per_batch=8, seed=0) as actors:
        actors.push(pushed, 3)
        pushed.apply_(lambda t: t.add_(5.0))  # changing the pushed tensors afterwards reaches no actor
        with torch.no_grad():
            for p in policy.parameters():
                p.mul_(-1.0)
        batch = actors.collect()
    assert (batch["policy_version"] == 3).all()
    torch.testing.assert_close(batch["action_log_prob"], log_prob(policy, weights.apply(lambda t: t + 1.0), batch),
                               rtol=0, atol=1e-5)
    # The learner's parameters are its own: pushing copied them, the actors never wrote back.
    torch.testing.assert_close(TensorDict.from_module(policy).detach(), -weights)


@pytest.mark.parametrize("call, message", [
    (dict(backend="threads"), "backend='threads' is not allowed: must be one of inline, process, ray"),
    (dict(actors=0), "actors=0 is not allowed: must be an integer >= 1"),
    (dict(frames_per_batch=2.5), "frames_per_batch=2.5 is not allowed: must be an integer >= 1"),
    (dict(asynchronous=True), "asynchronous=True is not allowed with backend='inline': use 'process' or 'ray'"),
])
def test_bad_arguments_are_refused_in_one_line(call, message):
    arguments = dict(backend="inline", actors=1, frames_per_batch=4, seed=0) | call
    with pytest.raises(ValueError) as error:
        make_actors(arguments.pop("backend"), CARTPOLE, small_policy(), **arguments)
    assert str(error.value) == message


def test_a_push_to_an_actor_out_of_range_is_refused():
    with make_actors("inline", CARTPOLE, small_policy(), actors=2, frames_per_batch=4, seed=0) as actors:
        with pytest.raises(ValueError, match=r"^actor=2 is not allowed: must be an integer in \[0, 1\] or None$"):
            actors.push(TensorDict.from_module(small_policy()), 1, actor=2)


@pytest.mark.slow
def test_process_actors_give_inline_batches_for_the_same_seed_and_pushes():
    # Two worker processes (spawned: a few seconds). Each worker has its own weights: a push
    # to actor 0 leaves actor 1 as it was, and the learner's in-place changes reach neither.
    policy, versions, batches = run_pattern("process")
    _, _, inline = run_pattern("inline")
    assert [b["policy_version"][:, 0].tolist() for b in batches] == expected_versions(5)
    for got, want in zip(batches, inline):
        assert got.batch_size == torch.Size([2, 16])
        for key in KEYS:
            assert torch.equal(got[key], want[key]), key
        assert_acted_with_recorded_versions(policy, versions, got)


@pytest.mark.slow
def test_a_process_that_shut_its_actors_down_exits(tmp_path):
    # Actors alive at the interpreter's exit (held at module level): TorchRL's weight-sync scheme,
    # left to the garbage collector then, hung the exit; shutdown() now closes it.
    import subprocess
    import sys

    script = tmp_path / "actors.py"
    script.write_text(
        "import functools\n"
        "from torchrl.envs import GymEnv\n"
        "from tests.test_actor_backends import small_policy\n"
        "from torchrl_delight.study.actors import make_actors\n"
        "if __name__ == '__main__':\n"
        "    actors = make_actors('process', functools.partial(GymEnv, 'CartPole-v1', categorical_action_encoding=True),\n"
        "                         small_policy(), actors=1, frames_per_batch=4, seed=0)\n"
        "    actors.collect()\n"
        "    actors.shutdown()\n"
        "    print('collected')\n"
    )
    from training import ROOT

    result = subprocess.run([sys.executable, str(script)], capture_output=True, text=True, cwd=ROOT, timeout=120,
                            env={**__import__("os").environ, "PYTHONPATH": str(ROOT)})
    assert result.returncode == 0, result.stderr
    assert result.stdout.strip() == "collected"


def collect_asynchronously(backend: str, batches: int) -> None:
    """Asynchronous actors, pushed every batch while they collect: each frame records the version it acted with."""
    policy = small_policy()
    versions = weight_versions(policy, batches + 1)
    seen = []
    with make_actors(backend, CARTPOLE, policy, actors=2, frames_per_batch=20, seed=7, asynchronous=True) as actors:
        for v in range(1, batches + 1):
            batch = actors.collect()
            assert batch.batch_size == torch.Size([1, 20])
            assert (batch["actor"] == batch["actor"][0, 0]).all()
            assert_acted_with_recorded_versions(policy, versions, batch)
            lag = (v - 1) - batch["policy_version"]  # the learner is at version v - 1: the lag is measured
            assert (lag >= 0).all()
            seen.append((int(batch["actor"][0, 0]), batch["policy_version"]))
            actors.push(versions[v], v)  # every actor, while they collect
    assert {actor for actor, _ in seen} == {0, 1}
    assert max(int(recorded.max()) for _, recorded in seen) >= batches - 4  # the pushes arrive as they run


@pytest.mark.slow
def test_asynchronous_process_actors_record_the_version_they_acted_with():
    collect_asynchronously("process", 12)


@pytest.mark.slow
def test_ray_actors_give_inline_batches_and_shut_down():
    ray = pytest.importorskip("ray")
    policy, versions, batches = run_pattern("ray", batches=3)
    _, _, inline = run_pattern("inline", batches=3)
    for got, want in zip(batches, inline):
        for key in KEYS:
            assert torch.equal(got[key], want[key]), key
        assert_acted_with_recorded_versions(policy, versions, got)
    assert not ray.is_initialized()  # the local Ray the actors started is shut down with them


@pytest.mark.slow  # a local Ray of their own: the one above reserved its CPUs for its actors only
def test_asynchronous_ray_actors_record_the_version_they_acted_with():
    pytest.importorskip("ray")
    collect_asynchronously("ray", 6)


def actor_learner_benchmark(monkeypatch):
    from training import ROOT

    monkeypatch.syspath_prepend(str(ROOT / "benchmarks"))
    import actor_learner

    return actor_learner


def test_the_throughput_benchmark_runs_and_writes_its_rows(tmp_path, monkeypatch, capsys):
    # A tiny inline-only run (this checks the script, not the speed: the figures are in docs/performance.md).
    bench, out = actor_learner_benchmark(monkeypatch), tmp_path / "actor_learner.json"
    bench.main(["--rows", "collection", "--tasks", "cartpole", "--backends", "inline", "--repeats", "1",
                "--batches", "2", "--frames", "8", "--out", str(out)])
    written = json.loads(out.read_text())["collection"]["cartpole"]
    assert written["measured"]["command"].startswith("python benchmarks/actor_learner.py --rows collection")
    rows = written["rows"]
    assert [(row["backend"], row["actors"]) for row in rows] == [("collector", 1), ("inline", 1), ("inline", 2), ("inline", 4)]
    assert all(row["steps_per_s"] > 0 and len(row["samples_ms"]) == 2 for row in rows)
    assert rows[0]["speedup"] == 1 and rows[1]["speedup_over_inline"] == 1
    assert "| inline, 2 actors |" in capsys.readouterr().out


@pytest.mark.parametrize("argv, message", [
    (["--repeats", "0"], "argument --repeats: 0 is not allowed: must be an integer >= 1"),
    (["--batches", "-2"], "argument --batches: -2 is not allowed: must be an integer >= 1"),
    (["--step-wait-ms", "-1"], "argument --step-wait-ms: -1 is not allowed: must be a number in [0, 1000]"),
    (["--frames", "6"], "--frames=6 is not allowed: must be a multiple of 4 (every actor count shares it)"),
])
def test_the_benchmark_refuses_bad_counts_in_one_line(tmp_path, monkeypatch, capsys, argv, message):
    bench = actor_learner_benchmark(monkeypatch)
    with pytest.raises(SystemExit) as refused:
        bench.main([*argv, "--out", str(tmp_path / "out.json")])
    assert refused.value.code == 2
    assert capsys.readouterr().err == f"error: {message}\n"
    assert list(tmp_path.iterdir()) == []


@pytest.mark.slow  # builds and trains both new tasks' learners
def test_the_benchmark_times_the_learner_on_both_new_tasks(tmp_path, monkeypatch):
    bench, out = actor_learner_benchmark(monkeypatch), tmp_path / "actor_learner.json"
    bench.main(["--rows", "learner", "--updates", "2", "--repeats", "1", "--out", str(out)])
    rows = json.loads(out.read_text())["learner"]["rows"]
    assert [row["env"] for row in rows] == ["digits", "reverse"]
    assert all(row["learner_updates_per_s"] > 0 and row["loop_updates_per_s"] > 0 for row in rows)
