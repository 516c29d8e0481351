"""Process-wide settings of a training run: threads, seeds, garbage collection."""

from __future__ import annotations

import contextlib
import ctypes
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


# glibc's mallopt parameter for the size from which allocations are mmapped.
_M_MMAP_THRESHOLD = -3


def return_large_blocks_to_the_os(threshold: int = 4 << 20) -> bool:
    """Have glibc mmap every allocation of ``threshold`` bytes or more, so freeing it returns it.

    By default glibc raises that threshold to the largest block freed so far (up to
    32 MiB), after which a population's per-update tensors, sized by its longest
    episode, are carved from the heap, which fragments and grows: a 20-member
    LunarLander group's process reached 14.6 GB and was killed. A fixed threshold keeps
    the large blocks out of the heap. Returns False where the C library is not glibc.
    """
    try:
        return bool(ctypes.CDLL("libc.so.6").mallopt(_M_MMAP_THRESHOLD, int(threshold)))
    except (OSError, AttributeError):
        return False
