"""Process-wide settings of a training run: threads, seeds, garbage collection, what its start-up imports."""

from __future__ import annotations

import contextlib
import ctypes
import gc
import importlib
import importlib.util
import random
import sys
import types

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


def return_large_blocks_to_the_os(threshold: int = (4 << 20) + (64 << 10)) -> bool:
    """Have glibc mmap every allocation of ``threshold`` bytes or more, so freeing it returns it.

    By default glibc raises that threshold to the largest block freed so far (up to
    32 MiB), after which a population's per-update tensors, sized by its longest
    episode, are carved from the heap, which fragments and grows: a 20-member
    LunarLander group's process reached 14.6 GB and was killed. A fixed threshold keeps
    the large blocks out of the heap. It sits a little above 4 MiB, not at it: batches are
    whole blocks of rows, so tensors of exactly 4 MiB are common (a 16-member group's
    512-step hidden layer), and mmapping each of them costs its pages' faults on every
    update (docs/performance.md, "Bitwise neighbours").
    Returns False where the C library is not glibc.
    """
    try:
        return bool(ctypes.CDLL("libc.so.6").mallopt(_M_MMAP_THRESHOLD, int(threshold)))
    except (OSError, AttributeError):
        return False


# Optional modules that TensorDict asks the import system for on every call of
# ``TensorDict.from_any``, which TensorDictModule makes for each tensor it writes.
PROBED_EVERY_CALL = ("pandas",)


@contextlib.contextmanager
def absent_modules_recorded(names=PROBED_EVERY_CALL):
    """Inside this block, each of ``names`` that is not installed is recorded as absent (``None`` in ``sys.modules``).

    TensorDict 0.14's ``TensorDict.from_any`` asks ``importlib.util.find_spec("pandas")``
    each time it runs, and every TensorDictModule output goes through it. Where pandas is
    not installed, each ask searches every ``sys.path`` entry for it (about 80 us here),
    several times an env step: a cheetah-run actor's step and its env's step take a fifth
    less time without it. A name that ``sys.modules`` maps to ``None`` is found absent at
    once, and ``import`` refuses it with ``ModuleNotFoundError`` as it refuses a module
    that is not installed, so nothing computes differently. The entries go when the block
    ends: code that reads a name in ``sys.modules`` as imported (scikit-learn's
    ``is_pandas_df``) would fail on them, and a training loop calls none. An installed
    module is left alone. Yields the names recorded.
    """
    recorded = [name for name in names if name not in sys.modules and importlib.util.find_spec(name) is None]
    for name in recorded:
        sys.modules[name] = None
    try:
        yield recorded
    finally:
        for name in recorded:
            if name in sys.modules and sys.modules[name] is None:
                del sys.modules[name]


# What TensorDict and TorchRL decorate their functions with while they are imported;
# each marks a function for torch.compile and changes nothing in eager execution.
_COMPILE_MARKERS = ("assume_constant_result", "allow_in_graph", "disable")


class _DeferredDynamo(types.ModuleType):
    """Stands in for ``torch._dynamo`` while TensorDict and TorchRL are imported (see :func:`deferred_torch_dynamo`).

    The compile markers pass functions through unchanged; any other attribute imports
    the real module and is read from it, so code holding this object still works. Its
    submodules cannot be imported while it stands in (that is refused in one line: the
    import system would run a second copy of one the real package has imported).
    """

    marking = True

    def __getattr__(self, name: str):
        if self.marking and name in _COMPILE_MARKERS:
            return _unmarked
        if self.marking and name == "__path__":  # the import system, importing a submodule
            raise ImportError("torch._dynamo's submodules cannot be imported inside deferred_torch_dynamo()")
        return getattr(_real_dynamo(self), name)


def _unmarked(fn=None, *args, **kwargs):
    """A compile marker's eager meaning: the function itself (``@marker`` and ``@marker(...)`` alike)."""
    return (lambda function: function) if fn is None else fn


def _uninstall(stand_in: _DeferredDynamo) -> None:
    """Take the stand-in out of ``sys.modules`` and ``torch``, where it still is."""
    if sys.modules.get("torch._dynamo") is stand_in:
        del sys.modules["torch._dynamo"]
    if torch.__dict__.get("_dynamo") is stand_in:
        del torch._dynamo


def _real_dynamo(stand_in: _DeferredDynamo):
    _uninstall(stand_in)
    return importlib.import_module("torch._dynamo")


@contextlib.contextmanager
def deferred_torch_dynamo():
    """Import TensorDict and TorchRL inside this block without importing ``torch._dynamo``.

    Both mark functions for ``torch.compile`` when they are defined, and that imports
    torch's compiler stack: 1.3-1.6 s of a run's start-up here, more than the rest of
    TensorDict and TorchRL together, for a training run that never compiles. Inside
    the block the markers leave functions as they are, which is what they do in eager
    execution; the real ``torch._dynamo`` is imported if anything reads more of it,
    and on first use after the block. What is imported here stays unmarked: functions
    defined in the block, and a marker a module binds to a name of its own there (e.g.
    ``from torch._dynamo import disable``), which stays a pass-through for good. A
    process that means to ``torch.compile`` such code should import it outside the
    block. Does nothing where ``torch._dynamo`` is already imported.
    """
    if "torch._dynamo" in sys.modules:
        yield
        return
    stand_in = _DeferredDynamo("torch._dynamo")
    stand_in.__spec__ = importlib.util.find_spec("torch._dynamo")  # found, not imported: for probes of the module
    sys.modules["torch._dynamo"] = stand_in
    torch._dynamo = stand_in
    try:
        yield
    finally:
        stand_in.marking = False
        _uninstall(stand_in)
