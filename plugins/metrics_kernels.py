"""Kernels of the built-in metrics (:mod:`formation.plugins.metrics`), on the contract of
:mod:`formation.kernels`, computed as the numpy methods compute them (numpy's summation
order, nan-propagating minima and maxima).

The streaming metrics keep their value in ``state[0]`` (and a window's latch
in ``state[1]``). The settling metrics keep (value, done, gain-switch time,
passage time, band-entry time, time counted so far) in ``state[0:6]``;
``data`` = (tolerance, hold - 1e-9, trigger is the gain switch[, the error is the lag
alone]).
"""

from __future__ import annotations

import math

import numpy as np

from formation.kernels import kernel
from formation.kernels.npmath import nan_max, nan_min, pairwise_sum

VALUE, DONE, SWITCH, PASSAGE, ENTERED, ELAPSED = range(6)
TOLERANCE, HOLD_SLACK, TRIGGER_SWITCH = range(3)
LEADER_ONLY = 3          # hold-band settling: the band is on the leader's lag alone


# -- settling -------------------------------------------------------------------

@kernel
def velocity_error(velocities, leader_velocity, scratch, sum_workspace):
    """``formation_velocity_error`` with numpy's summation order (``scratch``: the pair
    squares, then the lag squares)."""
    v, vl = velocities, leader_velocity
    n_agents, dim = v.shape
    three = dim == 3          # components written out: a loop over 2 or 3 costs more
    p = 0
    for i in range(n_agents):
        for j in range(i + 1, n_agents):
            x = v[i, 0] - v[j, 0]
            scratch[p] = x * x
            y = v[i, 1] - v[j, 1]
            scratch[p + 1] = y * y
            if three:
                z = v[i, 2] - v[j, 2]
                scratch[p + 2] = z * z
            p += dim
    spread = math.sqrt(0.0 + pairwise_sum(scratch, 0, p, sum_workspace))
    return spread + _lag(v, vl, scratch, p, sum_workspace)


@kernel
def _lag(v, vl, scratch, start, sum_workspace):
    """``sqrt(sum_i |v_i - v_vl|^2)`` with numpy's summation order, the squares written to
    ``scratch`` from ``start``."""
    dim = v.shape[1]
    q = start
    for i in range(v.shape[0]):
        x = v[i, 0] - vl[0]
        scratch[q] = x * x
        y = v[i, 1] - vl[1]
        scratch[q + 1] = y * y
        if dim == 3:
            z = v[i, 2] - vl[2]
            scratch[q + 2] = z * z
        q += dim
    return math.sqrt(0.0 + pairwise_sum(scratch, start, q - start, sum_workspace))


@kernel
def lag_error(velocities, leader_velocity, scratch, sum_workspace):
    """``leader_velocity_error`` with numpy's summation order (``scratch``: the lag squares)."""
    return _lag(velocities, leader_velocity, scratch, 0, sum_workspace)


@kernel
def settling_start_paper(data, tune, state):
    state[VALUE] = 0.0
    state[DONE] = 0.0


@kernel
def settling_start_hold(data, tune, state):
    state[VALUE] = np.nan
    state[DONE] = 0.0
    state[SWITCH] = np.nan
    state[PASSAGE] = np.nan
    state[ENTERED] = np.nan
    state[ELAPSED] = 0.0


@kernel
def paper_update(data, tune, state, dt, mode, leader_passed, velocities, leader_velocity,
                 scratch, sum_workspace):
    """:class:`PaperSettling`: count unsettled avoidance steps until settled after the passage."""
    settled = velocity_error(velocities, leader_velocity, scratch, sum_workspace) < data[TOLERANCE]
    done = state[DONE] != 0.0 or (leader_passed and settled)
    if not done and mode > 0 and not settled:
        state[VALUE] += dt
    state[DONE] = 1.0 if done else 0.0


@kernel
def hold_update(data, tune, state, t, mode, leader_passed, velocities, leader_velocity, scratch,
                sum_workspace):
    """:class:`HoldBandSettling`: from the trigger to the entry of a band held for ``hold`` s."""
    if data[LEADER_ONLY] != 0.0:
        error = lag_error(velocities, leader_velocity, scratch, sum_workspace)
    else:
        error = velocity_error(velocities, leader_velocity, scratch, sum_workspace)
    settled = error < data[TOLERANCE]
    if state[SWITCH] != state[SWITCH] and mode > 0:
        state[SWITCH] = t
    if state[PASSAGE] != state[PASSAGE] and leader_passed:
        state[PASSAGE] = t
    inside = leader_passed and settled
    if inside and state[ENTERED] != state[ENTERED]:
        state[ENTERED] = t
    if not inside:
        state[ENTERED] = np.nan
    entered = state[ENTERED]
    done = state[DONE] != 0.0
    held = inside and not done and (t - entered >= data[HOLD_SLACK])
    if data[TRIGGER_SWITCH] != 0.0:
        switch = state[SWITCH]
        start = state[PASSAGE] if switch != switch else switch
    else:
        start = state[PASSAGE]
    if held:
        state[VALUE] = entered - start
    done = done or held
    if not done and start == start:
        # counted so far: to the band entry while inside, else to now (never decreases)
        state[ELAPSED] = (entered if inside else t) - start
    state[DONE] = 1.0 if done else 0.0


@kernel
def settling_value(data, tune, state):
    return state[VALUE]


@kernel
def settling_done(data, tune, state):
    return state[DONE] != 0.0


@kernel
def paper_partial(data, tune, state):
    return state[VALUE]


@kernel
def hold_partial(data, tune, state):
    return state[VALUE] if state[DONE] != 0.0 else state[ELAPSED]


# -- streaming metrics ------------------------------------------------------------

@kernel
def start_inf(data, tune, state):
    """A minimum's start: ``+inf`` (and a shut window)."""
    state[0] = np.inf
    if state.shape[0] > 1:
        state[1] = 0.0


@kernel
def value(data, tune, state):
    return state[0]


@kernel
def min_agent_update(data, tune, state, closest_pair_distance):
    state[0] = nan_min(state[0], closest_pair_distance)


@kernel
def avoidance_agent_update(data, tune, state, leader_obstacle_distance, closest_pair_distance):
    """:class:`AvoidanceAgentDistance`: the closest pair once the leader came within
    ``data[0]`` of an obstacle core (the window, ``state[1]``, stays open)."""
    if leader_obstacle_distance < data[0]:
        state[1] = 1.0
    if state[1] != 0.0:
        state[0] = nan_min(state[0], closest_pair_distance)


@kernel
def min_obstacle_update(data, tune, state, min_clearance, obstacle_radius):
    if obstacle_radius.shape[0] > 0:
        state[0] = nan_min(state[0], min_clearance)


@kernel
def saturated_update(data, tune, state, saturated):
    count = 0
    for i in range(saturated.shape[0]):
        if saturated[i]:
            count += 1
    state[0] += count


@kernel
def peak_speed_update(data, tune, state, velocities):
    """The fastest agent's speed so far (nan-propagating)."""
    v = velocities
    three = v.shape[1] == 3
    fastest = -np.inf
    for i in range(v.shape[0]):
        s = 0.0
        s += v[i, 0] * v[i, 0]
        s += v[i, 1] * v[i, 1]
        if three:
            s += v[i, 2] * v[i, 2]
        fastest = nan_max(fastest, s)
    state[0] = nan_max(state[0], math.sqrt(fastest))


@kernel
def effort_update(data, tune, state, dt, acceleration, scratch, sum_workspace):
    """``sum |u|^2 dt`` with numpy's summation order of the squares."""
    a = acceleration
    dim = a.shape[1]
    three = dim == 3
    q = 0
    for i in range(a.shape[0]):
        scratch[q] = a[i, 0] * a[i, 0]
        scratch[q + 1] = a[i, 1] * a[i, 1]
        if three:
            scratch[q + 2] = a[i, 2] * a[i, 2]
        q += dim
    state[0] += (0.0 + pairwise_sum(scratch, 0, q, sum_workspace)) * dt


@kernel
def final_leader_update(data, tune, state, positions, leader_position):
    """The largest agent-leader distance at the latest observed step (nan-propagating)."""
    r, rl = positions, leader_position
    three = r.shape[1] == 3
    farthest = -np.inf
    for i in range(r.shape[0]):
        s = 0.0
        s += (r[i, 0] - rl[0]) * (r[i, 0] - rl[0])
        s += (r[i, 1] - rl[1]) * (r[i, 1] - rl[1])
        if three:
            s += (r[i, 2] - rl[2]) * (r[i, 2] - rl[2])
        farthest = nan_max(farthest, math.sqrt(s))
    state[0] = farthest
