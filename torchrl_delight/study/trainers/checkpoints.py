"""A run's checkpoint: written atomically, read back without unpickling arbitrary objects."""

from __future__ import annotations

import random
from pathlib import Path

import numpy as np
import torch

from torchrl_delight.study.runlog import CHECKPOINT_FILE, atomic_write_bytes


def rng_state() -> dict:
    return {"torch": torch.get_rng_state(), "numpy": np.random.get_state(), "python": random.getstate()}


def set_rng_state(state: dict) -> None:
    torch.set_rng_state(state["torch"])
    np.random.set_state(state["numpy"])
    random.setstate(state["python"])


def save_checkpoint(run_dir: Path, state: dict) -> None:
    atomic_write_bytes(Path(run_dir) / CHECKPOINT_FILE, lambda handle: torch.save(state, handle))


def load_checkpoint(run_dir: Path) -> dict | None:
    path = Path(run_dir) / CHECKPOINT_FILE
    if not path.exists():
        return None
    return torch.load(path, weights_only=False)
