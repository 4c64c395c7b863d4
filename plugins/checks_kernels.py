"""Kernels of the built-in failure checks (:mod:`formation.plugins.checks`), on the contract
of :mod:`formation.kernels`; ``data[0]`` is the check's threshold."""

from __future__ import annotations

import math

from formation.kernels import kernel


@kernel
def separation(data, tune, closest_pair_distance):
    """:class:`AgentSeparation`: the closest pair nearer than ``data[0]``."""
    return closest_pair_distance < data[0]


@kernel
def clearance(data, tune, min_clearance, obstacle_radius):
    """:class:`ObstacleClearance`: an agent nearer an obstacle's surface than ``data[0]``."""
    return obstacle_radius.shape[0] > 0 and min_clearance < data[0]


@kernel
def finite(data, tune, positions, velocities):
    """:class:`FiniteState`: any position or velocity component inf or nan."""
    r, v = positions, velocities
    three = r.shape[1] == 3
    hit = False
    for i in range(r.shape[0]):
        ok = (math.isfinite(r[i, 0]) and math.isfinite(v[i, 0]) and math.isfinite(r[i, 1])
              and math.isfinite(v[i, 1]))
        if three:
            ok = ok and math.isfinite(r[i, 2]) and math.isfinite(v[i, 2])
        if not ok:
            hit = True
    return hit
