"""A run's checkpoint: written atomically, read back without unpickling arbitrary objects."""

from __future__ import annotations

import random
from pathlib import Path

import numpy as np
import torch

from torchrl_delight.study.config import ConfigError
from torchrl_delight.study.runlog import CHECKPOINT_FILE, atomic_write_bytes, unreadable_checkpoint


def rng_state() -> dict:
    """The process's RNG states as tensors and plain values (what a weights-only load accepts)."""
    _, keys, position, has_gauss, gauss = np.random.get_state()
    numpy_state = {"keys": torch.from_numpy(keys.astype(np.int64)), "pos": int(position),
                   "has_gauss": int(has_gauss), "gauss": float(gauss)}
    return {"torch": torch.get_rng_state(), "numpy": numpy_state, "python": random.getstate()}


def set_rng_state(state: dict) -> None:
    torch.set_rng_state(state["torch"])
    numpy_state = state["numpy"]
    np.random.set_state(("MT19937", numpy_state["keys"].numpy().astype(np.uint32), numpy_state["pos"],
                         numpy_state["has_gauss"], numpy_state["gauss"]))
    random.setstate(state["python"])


def save_checkpoint(run_dir: Path, state: dict) -> None:
    atomic_write_bytes(Path(run_dir) / CHECKPOINT_FILE, lambda handle: torch.save(state, handle))


def load_checkpoint(run_dir: Path) -> dict | None:
    """The run's checkpoint, or None if it has none.

    Loaded with ``weights_only=True``: tensors and plain containers only, so a file
    in a run directory cannot run code when the run resumes. A file that cannot be
    read (truncated, corrupt, or holding other objects) is a one-line
    :class:`ConfigError` that names it and says what to do.
    """
    path = Path(run_dir) / CHECKPOINT_FILE
    if not path.exists():
        return None
    try:
        return torch.load(path, weights_only=True)
    except Exception as error:  # torch raises several kinds (zip reader, unpickler, EOF)
        raise ConfigError(unreadable_checkpoint(path, error)) from None
