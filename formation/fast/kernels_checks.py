"""Kernel of the failure checks: the index of the first check that fires on a state."""

from __future__ import annotations

import math

from .codes import CHECK_CLEARANCE, CHECK_SEPARATION
from .jit import INLINE, kernel


@kernel(INLINE)
def _not_finite(r, v):
    """Any position or velocity component inf or nan (:class:`FiniteState`)."""
    hit = False
    for i in range(r.shape[0]):
        for d in range(r.shape[1]):
            if not (math.isfinite(r[i, d]) and math.isfinite(v[i, d])):
                hit = True
    return hit


@kernel(INLINE)
def _first_failure(check_kind, check_par, closest, clearance, n_obs, r, v):
    """Index of the first check (in the scenario's order) that fires, or -1.

    ``closest``: the closest agent pair's distance; ``clearance``: the smallest
    distance of an agent to an obstacle's surface (meaningless without obstacles).
    """
    for c in range(check_kind.shape[0]):
        kind = check_kind[c]
        if kind == CHECK_SEPARATION:
            hit = closest < check_par[c]
        elif kind == CHECK_CLEARANCE:
            hit = n_obs > 0 and clearance < check_par[c]
        else:  # CHECK_FINITE
            hit = _not_finite(r, v)
        if hit:
            return c
    return -1
