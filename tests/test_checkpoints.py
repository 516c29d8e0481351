"""Checkpoints: loaded weights-only (a file cannot run code on resume), and a damaged one is one line
that names it, with metrics.csv left as it was."""

import pytest
import torch

from torchrl_delight.study.cli import check_command_line
from torchrl_delight.study.config import ConfigError
from training import CONFIG_DIR, metrics, train_command, train_in_process, without_wall_time

RESUMABLE = [
    ("dpg", []),
    ("delight_dqn", ["method.learning_starts=32"]),
    ("delight_dqn", ["method.learning_starts=32", "buffer.prioritized=true"]),
]


@pytest.mark.parametrize("method, extra", RESUMABLE)
def test_a_run_continued_from_its_checkpoint_gives_the_uninterrupted_metrics(tmp_path, method, extra):
    args = [f"method={method}", "checkpoint_every=3", *extra]
    train_in_process(tmp_path / "full", *args, "episodes=6")
    train_in_process(tmp_path / "cut", *args, "episodes=3")
    # Every entry of the checkpoint is a tensor or a plain container.
    torch.load(tmp_path / "cut" / "checkpoint.pt", weights_only=True)
    train_in_process(tmp_path / "cut", *args, "episodes=6", "resume=true")
    assert without_wall_time(metrics(tmp_path / "cut")) == without_wall_time(metrics(tmp_path / "full"))


def interrupted_run(run_dir):
    train_in_process(run_dir, "episodes=4", "checkpoint_every=2")
    (run_dir / "summary.json").unlink()  # as if killed after its last checkpoint
    return (run_dir / "metrics.csv").read_bytes()


def assert_refused_in_one_line(message, run_dir, metrics_before):
    message = message.strip()
    assert message.splitlines() == [message]
    assert message.startswith(f"{run_dir / 'checkpoint.pt'} cannot be read (")
    assert message.endswith("restore it, or delete it and rerun with resume=auto to start this run over")
    assert (run_dir / "metrics.csv").read_bytes() == metrics_before
    assert not (run_dir / "summary.json").exists()


def refusal(run_dir, resume="true"):
    """What resuming ``run_dir`` is refused with: train.py's message, from the run's own check."""
    with pytest.raises(ConfigError) as info:
        train_in_process(run_dir, "episodes=6", "checkpoint_every=2", f"resume={resume}")
    return str(info.value)


def truncate(checkpoint):
    checkpoint.write_bytes(checkpoint.read_bytes()[: checkpoint.stat().st_size // 2])


@pytest.mark.parametrize("resume", ["true", "auto"])
def test_a_truncated_checkpoint_is_refused_in_one_line_and_metrics_are_untouched(tmp_path, resume):
    before = interrupted_run(tmp_path)
    truncate(tmp_path / "checkpoint.pt")
    # Refused up front, before Hydra writes anything, and by the run's own check.
    with pytest.raises(ConfigError) as info:
        check_command_line(["episodes=6", "checkpoint_every=2", f"resume={resume}", f"hydra.run.dir={tmp_path}"], CONFIG_DIR)
    assert_refused_in_one_line(str(info.value), tmp_path, before)
    assert_refused_in_one_line(refusal(tmp_path, resume), tmp_path, before)


@pytest.mark.slow
def test_train_py_refuses_a_truncated_checkpoint_with_one_line_on_stderr_and_exit_code_2(tmp_path):
    before = interrupted_run(tmp_path)
    truncate(tmp_path / "checkpoint.pt")
    result = train_command("episodes=6", "checkpoint_every=2", "resume=true", f"hydra.run.dir={tmp_path}")
    assert result.returncode == 2, result.stderr
    assert result.stderr.startswith("error: ")
    assert_refused_in_one_line(result.stderr.removeprefix("error: "), tmp_path, before)


class _RunsCodeWhenUnpickled:
    def __init__(self, marker):
        self.marker = marker

    def __reduce__(self):
        return (self.marker.__class__.touch, (self.marker,))


def test_a_checkpoint_holding_other_objects_is_refused_without_running_them(tmp_path):
    before = interrupted_run(tmp_path)
    marker = tmp_path / "code-ran"
    torch.save({"episode": 2, "payload": _RunsCodeWhenUnpickled(marker)}, tmp_path / "checkpoint.pt")
    assert_refused_in_one_line(refusal(tmp_path), tmp_path, before)
    assert not marker.exists()


def test_a_checkpoint_of_another_layout_is_refused_in_one_line(tmp_path):
    before = interrupted_run(tmp_path)
    checkpoint = torch.load(tmp_path / "checkpoint.pt", weights_only=True)
    torch.save({"episode": 2, "env_steps": 40, "wall_seconds": 1.0}, tmp_path / "checkpoint.pt")
    message = refusal(tmp_path)
    assert_refused_in_one_line(message, tmp_path, before)
    assert "it records no config to check the resume against: written by another version of train.py" in message
    del checkpoint["member"]  # the run's own config, but no member state
    torch.save(checkpoint, tmp_path / "checkpoint.pt")
    message = refusal(tmp_path)
    assert_refused_in_one_line(message, tmp_path, before)
    assert "it holds no member state: written by another version of train.py" in message


def test_a_checkpoint_of_other_parameter_shapes_is_refused_in_one_line(tmp_path):
    before = interrupted_run(tmp_path)
    checkpoint = torch.load(tmp_path / "checkpoint.pt", weights_only=True)
    params = checkpoint["member"]["params"]
    params[0] = params[0].t().contiguous()  # as an earlier version laid out the first layer's weights
    torch.save(checkpoint, tmp_path / "checkpoint.pt")
    message = refusal(tmp_path)
    assert_refused_in_one_line(message, tmp_path, before)
    assert "written by another version of train.py or for another network" in message
