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
    hit = False
    for i in range(positions.shape[0]):
        for d in range(positions.shape[1]):
            if not (math.isfinite(positions[i, d]) and math.isfinite(velocities[i, d])):
                hit = True
    return hit
