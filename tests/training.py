"""Helpers that run train.py in-process (fast) or as a command (what users type)."""

import csv
import json
import os
import subprocess
import sys
from pathlib import Path

from hydra import compose, initialize_config_dir
from hydra.core.global_hydra import GlobalHydra

from torchrl_delight.study.app import run

ROOT = Path(__file__).resolve().parents[1]
CONFIG_DIR = ROOT / "conf"


def compose_config(overrides):
    GlobalHydra.instance().clear()
    with initialize_config_dir(config_dir=str(CONFIG_DIR), version_base="1.3"):
        return compose(config_name="config", overrides=["progress=false", *overrides])


def train_in_process(run_dir, *overrides):
    """Run one training job as train.py would, without starting a Python process."""
    run_dir = Path(run_dir)
    run_dir.mkdir(parents=True, exist_ok=True)
    return run(compose_config(list(overrides)), run_dir)


def train_command(*args, cwd=ROOT, check=False, timeout=600, missing=(), **kwargs):
    """``python train.py *args``; ``missing`` names modules to make unimportable, as if not installed."""
    env = {**os.environ, "RL_WARNINGS": "False", "PYTHONUNBUFFERED": "1"}
    command = [sys.executable, str(ROOT / "train.py"), *args]
    if missing:
        # A None entry in sys.modules makes `import name` fail and find_spec report no module.
        code = (
            "import runpy, sys; sys.modules.update(dict.fromkeys(sys.argv[1].split(','))); "
            "sys.argv = sys.argv[2:]; runpy.run_path(sys.argv[0], run_name='__main__')"
        )
        command = [sys.executable, "-c", code, ",".join(missing), *command[1:]]
    return subprocess.run(command, cwd=cwd, env=env, capture_output=True, text=True, check=check, timeout=timeout, **kwargs)


def metrics(run_dir):
    with open(Path(run_dir) / "metrics.csv", newline="") as handle:
        return list(csv.DictReader(handle))


def without_wall_time(rows):
    return [{k: v for k, v in row.items() if k != "wall_seconds"} for row in rows]


def summary(run_dir):
    return json.loads((Path(run_dir) / "summary.json").read_text())
