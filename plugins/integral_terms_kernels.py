"""Kernels of the stateful terms (:mod:`formation.plugins.integral_terms`), on the contract of
:mod:`formation.kernels`: ``prepare`` advances the state once a step, ``accelerate`` reads it."""

from __future__ import annotations

from formation.kernels import kernel
from formation.kernels.npmath import nan_max, nan_min

from .terms_kernels import leader_offset


@kernel
def ring_integral_advance(data, tune, state, dt, positions, leader_position):
    """:meth:`LeaderRingIntegral.advance`: ``state[i] = clip(state[i] + e_i dt, -limit, limit)``
    with ``e_i = |r_i - r_vl| - data[0]``, ``limit = tune[0]``."""
    limit = tune[0]
    for i in range(positions.shape[0]):
        ox, oy, oz, dist = leader_offset(i, positions, leader_position)
        state[i] = nan_min(nan_max(state[i] + (dist - data[0]) * dt, -limit), limit)


@kernel
def ring_integral_push(i, gain, data, tune, state, positions, leader_position):
    """:class:`LeaderRingIntegral`: ``-gain * (r_i - r_vl) / |r_i - r_vl| * state[i]``."""
    ox, oy, oz, dist = leader_offset(i, positions, leader_position)
    integral = state[i]
    return (-gain * (ox / dist * integral), -gain * (oy / dist * integral),
            -gain * (oz / dist * integral))
