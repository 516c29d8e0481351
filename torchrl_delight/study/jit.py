"""Functions compiled by Numba where first used, kept in Numba's on-disk cache.

Numba is imported on the first call, not with this module: only runs that use a
compiled function pay for loading it. Compiled without fast-math: no operation is
reassociated, fused or approximated, so the results are those of the same float
operations in Python and NumPy.
"""

from __future__ import annotations

import functools


@functools.cache
def compiled(function, signature: str | None = None):
    """``function`` compiled by Numba (for its one ``signature``, where given; else for each argument type it meets)."""
    import numba

    return numba.njit(signature, cache=True)(function) if signature else numba.njit(cache=True)(function)
