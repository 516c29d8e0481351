"""The gate's argument checks, in a module without heavy imports.

The losses use them, and so does ``train.py``'s command-line check, which must not
wait for torch to be imported before it reports a bad value.
"""

from __future__ import annotations

import math
from numbers import Real

GATE_KINDS = ("sigmoid", "hard", "none")


def check_gate_arguments(
    *,
    eta=1.0,
    gate: str = "sigmoid",
    threshold=0.0,
    surprisal_clip=None,
) -> None:
    """Raise a one-line ``ValueError`` naming the first bad argument and what is allowed."""
    if not is_real_number(eta) or not math.isfinite(eta) or eta <= 0:
        raise ValueError(f"eta must be a finite positive number, got {eta!r}")
    if gate not in GATE_KINDS:
        raise ValueError(f"gate must be one of {', '.join(GATE_KINDS)}; got {gate!r}")
    if not is_real_number(threshold) or not math.isfinite(threshold):
        raise ValueError(f"threshold must be a finite number, got {threshold!r}")
    if surprisal_clip is not None and (
        not is_real_number(surprisal_clip) or not math.isfinite(surprisal_clip) or surprisal_clip <= 0
    ):
        raise ValueError(
            f"surprisal_clip must be None or a finite positive number, got {surprisal_clip!r}"
        )


def is_real_number(value) -> bool:
    """A real number that is not a bool (``True`` is an ``int`` in Python)."""
    return isinstance(value, Real) and not isinstance(value, bool)
