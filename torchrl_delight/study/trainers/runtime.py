"""Process-wide settings of a training run: threads, seeds, garbage collection."""

from __future__ import annotations

import contextlib
import gc
import random

import numpy as np
import torch


def seed_everything(seed: int, threads: int) -> None:
    torch.set_num_threads(threads)
    torch.manual_seed(seed)
    np.random.seed(seed)
    random.seed(seed)


@contextlib.contextmanager
def fewer_gc_pauses(gen0_threshold: int = 50_000):
    """Run the training loop with rarer cyclic-garbage collections.

    Every update allocates many short-lived Python objects (TensorDicts, tensors), so
    the default threshold (700 allocations) collects every few env steps; this cost
    the DQN pipeline ~10% of its time here. Objects that exist before the loop (the
    modules, the buffer) are frozen out of collection; settings are restored after.
    """
    old = gc.get_threshold()
    gc.freeze()
    gc.set_threshold(gen0_threshold, *old[1:])
    try:
        yield
    finally:
        gc.set_threshold(*old)
        gc.unfreeze()
