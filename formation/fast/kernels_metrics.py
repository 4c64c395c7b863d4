"""Kernels of the metrics: the settling metrics' streaming state and every other metric.

Settling state, one float64 array per candidate (slots ``S_*``): the value
(the settling time counted), whether it is done, and the hold band's times
(gain switch, passage, band entry: ``nan`` until they happen) and the time
elapsed so far. Everything else a metric streams is one float64 per metric
(``values``), and a windowed metric keeps whether its window is open in
``windows`` (one float64 per metric, 0 or 1).
"""

from __future__ import annotations

import math

import numpy as np

from .codes import (F_HOLD_SLACK, F_TOLERANCE, I_SETTLE, I_TRIGGER_SWITCH,
                    METRIC_AVOIDANCE_AGENT, METRIC_FINAL_LEADER, METRIC_MIN_AGENT,
                    METRIC_MIN_OBSTACLE, METRIC_PEAK_SPEED, METRIC_SATURATED, SETTLE_PAPER)
from .jit import INLINE, STEP, kernel
from .npmath import _nan_max, _nan_min, _sum

S_VALUE, S_DONE, S_SWITCH, S_PASSAGE, S_ENTERED, S_ELAPSED = range(6)
N_S = 6


@kernel(INLINE)
def _velocity_error(v, vl, pair_buf, lag_buf, stack, left):
    """formation_velocity_error with numpy's summation order."""
    n_agents, dim = v.shape
    p = 0
    for i in range(n_agents):
        for j in range(i + 1, n_agents):
            for d in range(dim):
                x = v[i, d] - v[j, d]
                pair_buf[p] = x * x
                p += 1
    q = 0
    for i in range(n_agents):
        for d in range(dim):
            x = v[i, d] - vl[d]
            lag_buf[q] = x * x
            q += 1
    spread = math.sqrt(0.0 + _sum(pair_buf, p, stack, left))
    return spread + math.sqrt(0.0 + _sum(lag_buf, q, stack, left))


@kernel(STEP)
def _settling_start(ipar, state):
    """Initial settling state: value 0 (paper) or nan (hold band), nothing happened yet."""
    state[S_VALUE] = 0.0 if ipar[I_SETTLE] == SETTLE_PAPER else np.nan
    state[S_DONE] = 0.0
    state[S_SWITCH] = np.nan
    state[S_PASSAGE] = np.nan
    state[S_ENTERED] = np.nan
    state[S_ELAPSED] = 0.0


@kernel(STEP)
def _settling_partial(ipar, state):
    """The settling time counted so far (the final value once done)."""
    if ipar[I_SETTLE] == SETTLE_PAPER or state[S_DONE] != 0.0:
        return state[S_VALUE]
    return state[S_ELAPSED]


@kernel(INLINE)
def _paper_settling(state, mode, passed, settled, dt):
    """PaperSettling: count unsettled avoidance steps until settled after the passage."""
    done = state[S_DONE] != 0.0 or (passed and settled)
    if not done and mode > 0 and not settled:
        state[S_VALUE] += dt
    state[S_DONE] = 1.0 if done else 0.0


@kernel(INLINE)
def _hold_settling(state, t, mode, passed, settled, slack, trigger_switch):
    """HoldBandSettling: from the trigger to the entry of a band held for ``hold`` s."""
    if state[S_SWITCH] != state[S_SWITCH] and mode > 0:
        state[S_SWITCH] = t
    if state[S_PASSAGE] != state[S_PASSAGE] and passed:
        state[S_PASSAGE] = t
    inside = passed and settled
    if inside and state[S_ENTERED] != state[S_ENTERED]:
        state[S_ENTERED] = t
    if not inside:
        state[S_ENTERED] = np.nan
    entered = state[S_ENTERED]
    done = state[S_DONE] != 0.0
    held = inside and not done and (t - entered >= slack)
    if trigger_switch:
        switch = state[S_SWITCH]
        start = state[S_PASSAGE] if switch != switch else switch
    else:
        start = state[S_PASSAGE]
    if held:
        state[S_VALUE] = entered - start
    done = done or held
    if not done and start == start:
        # counted so far: to the band entry while inside, else to now (never decreases)
        state[S_ELAPSED] = (entered if inside else t) - start
    state[S_DONE] = 1.0 if done else 0.0


@kernel(INLINE)
def _settling(ipar, fpar, state, t, mode, passed, v, vl, dt, pair_buf, lag_buf, stack, left):
    """One observed step of the settling metric; returns (done, partial)."""
    error = _velocity_error(v, vl, pair_buf, lag_buf, stack, left)
    settled = error < fpar[F_TOLERANCE]
    if ipar[I_SETTLE] == SETTLE_PAPER:
        _paper_settling(state, mode, passed, settled, dt)
    else:
        _hold_settling(state, t, mode, passed, settled, fpar[F_HOLD_SLACK],
                       ipar[I_TRIGGER_SWITCH] == 1)
    return state[S_DONE] != 0.0, _settling_partial(ipar, state)


@kernel(STEP)
def _metrics_start(metric_kind, values, windows):
    """Initial value of every metric: +inf for the minima, 0 for the rest; every window shut."""
    for m in range(metric_kind.shape[0]):
        kind = metric_kind[m]
        minimum = (kind == METRIC_MIN_AGENT or kind == METRIC_MIN_OBSTACLE
                   or kind == METRIC_AVOIDANCE_AGENT)
        values[m] = np.inf if minimum else 0.0
        windows[m] = 0.0


@kernel(INLINE)
def _peak_speed(v):
    """The fastest agent's speed (nan-propagating)."""
    fastest = -np.inf
    for i in range(v.shape[0]):
        s = 0.0
        for d in range(v.shape[1]):
            s += v[i, d] * v[i, d]
        fastest = _nan_max(fastest, s)
    return math.sqrt(fastest)


@kernel(INLINE)
def _farthest_from_leader(r, rl):
    """The largest agent-leader distance (nan-propagating, as numpy's max of the roots)."""
    farthest = -np.inf
    for i in range(r.shape[0]):
        s = 0.0
        for d in range(r.shape[1]):
            s += (r[i, d] - rl[d]) * (r[i, d] - rl[d])
        farthest = _nan_max(farthest, math.sqrt(s))
    return farthest


@kernel(INLINE)
def _effort(a, lag_buf, stack, left):
    """Sum of the squared command components, numpy's summation order."""
    q = 0
    for i in range(a.shape[0]):
        for d in range(a.shape[1]):
            lag_buf[q] = a[i, d] * a[i, d]
            q += 1
    return 0.0 + _sum(lag_buf, q, stack, left)


@kernel(INLINE)
def _metrics(metric_kind, metric_par, values, windows, lod, closest, clearance, n_obs, sat, r, rl,
             v, a, dt, lag_buf, stack, left):
    """One observed step of every metric other than the settling one.

    ``lod`` is the leader's distance to the nearest obstacle core at this
    step, ``closest`` the closest agent pair's distance.
    """
    for m in range(metric_kind.shape[0]):
        kind = metric_kind[m]
        if kind == METRIC_MIN_AGENT:
            values[m] = _nan_min(values[m], closest)
        elif kind == METRIC_AVOIDANCE_AGENT:
            if lod < metric_par[m]:
                windows[m] = 1.0
            if windows[m] != 0.0:
                values[m] = _nan_min(values[m], closest)
        elif kind == METRIC_MIN_OBSTACLE:
            if n_obs > 0:
                values[m] = _nan_min(values[m], clearance)
        elif kind == METRIC_SATURATED:
            count = 0
            for i in range(sat.shape[0]):
                if sat[i]:
                    count += 1
            values[m] += count
        elif kind == METRIC_PEAK_SPEED:
            values[m] = _nan_max(values[m], _peak_speed(v))
        elif kind == METRIC_FINAL_LEADER:
            values[m] = _farthest_from_leader(r, rl)
        else:  # METRIC_EFFORT
            values[m] += _effort(a, lag_buf, stack, left) * dt
