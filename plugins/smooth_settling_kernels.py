"""Kernels of :class:`formation.plugins.smooth_settling.InterpolatedSettling`, computed as its
numpy methods compute them: ``state`` = (value, done, previous error, previous step counted),
``data`` = (tolerance,)."""

from __future__ import annotations

import numpy as np

from formation.kernels import kernel
from formation.plugins.metrics_kernels import velocity_error


@kernel
def start(data, tune, state):
    state[0] = 0.0
    state[1] = 0.0
    state[2] = np.nan
    state[3] = 0.0


@kernel
def _share(before, after, tolerance):
    if not (abs(before) < np.inf and abs(after) < np.inf):
        return 1.0
    out_before, out_after = before >= tolerance, after >= tolerance
    if out_before and out_after:
        return 1.0
    if out_before:
        return (before - tolerance) / (before - after)
    if out_after:
        return (after - tolerance) / (after - before)
    return 0.0


@kernel
def update(data, tune, state, dt, mode, leader_passed, velocities, leader_velocity, scratch,
           sum_workspace):
    error = velocity_error(velocities, leader_velocity, scratch, sum_workspace)
    tolerance = data[0]
    if state[3] != 0.0:
        state[0] += _share(state[2], error, tolerance) * dt
    done = state[1] != 0.0 or (leader_passed and error < tolerance)
    state[1] = 1.0 if done else 0.0
    state[3] = 1.0 if (not done and mode > 0) else 0.0
    state[2] = error


@kernel
def value(data, tune, state):
    return state[0] if state[1] != 0.0 else np.nan
