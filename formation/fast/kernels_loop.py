"""The step loop: one candidate from its first step to its own stop, in either step order.

:func:`_simulate_one` is what the drivers call per candidate. The model's
description (``gains`` ... ``ipar``, see :func:`formation.fast.packing.pack`)
is passed through unchanged; ``values`` and ``windows`` (one float64 per
metric each) and ``settle`` (:mod:`formation.fast.kernels_metrics`' settling
state) stream the observations.

:func:`_simulate_one` allocates a candidate's state and scratch arrays once.
The step loop, :func:`_run` (both step orders in one loop, so that its
helpers are compiled into it once), is compiled without reference counting,
and every helper it calls per step is inlined into it (numba's
``inline="always"``; helpers of scalars only are left to LLVM, which inlines
them): a step calls nothing but numpy's power loop. A call would cost 30-40
ns for the arrays it passes, a step costs about 350 ns.
The state of step ``k + 1`` is copied over that of step ``k`` (swapping
array references would cost reference-count updates every step).
"""

from __future__ import annotations

import numpy as np

from .codes import (F_CAP, F_DT, F_HYSTERESIS, I_HAS_CAP, I_ORDER, I_SCHED, I_STEPS, O_REASON,
                    O_SETTLED, O_STEPS, ORDER_PAPER)
from .jit import INLINE, ONE_RUN, STEP, kernel
from .kernels_checks import _first_failure
from .kernels_context import _context, _schedule
from .kernels_dynamics import _propagate
from .kernels_metrics import (N_S, S_DONE, S_VALUE, _metrics, _metrics_start, _settling,
                              _settling_partial, _settling_start)
from .kernels_terms import _control


@kernel(ONE_RUN)
def _scratch(n_agents, dim, n_obs, n_terms):
    """Per-candidate scratch: obstacle distances (O, A), directions (O, A, D), passed latch (O,);
    obstacle strengths (T, A, O) and the call of numpy's power loop on ``pow_work`` (bases
    [0, n), the exponent [n], results [n + 1, 2 n + 1) for n = A O); summation buffers."""
    od = np.empty((n_obs, n_agents))
    odir = np.empty((n_obs, n_agents, dim))
    passed = np.zeros(n_obs, dtype=np.bool_)
    strength = np.zeros((n_terms, n_agents, n_obs))
    pow_work = np.zeros(2 * n_agents * n_obs + 1)
    pow_call = np.zeros(7, dtype=np.int64)     # args[3], dimensions[1], steps[3]
    pow_call[0] = pow_work.ctypes.data
    pow_call[4] = 8
    pow_call[5] = 0                            # a scalar exponent, as ``array ** power``
    pow_call[6] = 8
    pair_buf = np.empty(max(n_agents * (n_agents - 1) // 2 * dim, 1))
    lag_buf = np.empty(n_agents * dim)
    sum_stack = np.zeros((3, 64), dtype=np.int64)      # scratch of _pairwise_sum
    sum_left = np.zeros(64)
    return od, odir, passed, strength, pow_work, pow_call, pair_buf, lag_buf, sum_stack, sum_left


@kernel(INLINE)
def _observe(t, mode, passed, lod, closest, clearance, r, v, rl, vl, a, sat, n_obs, check_kind,
             check_par, metric_kind, metric_par, fpar, ipar, values, windows, settle, pair_buf,
             lag_buf, stack, left):
    """Checks, settling and metrics on one state.

    Returns (index of the failed check or -1, whether the run stops).
    """
    reason = _first_failure(check_kind, check_par, closest, clearance, n_obs, r, v)
    done, partial = _settling(ipar, fpar, settle, t, mode, passed, v, vl, fpar[F_DT], pair_buf,
                              lag_buf, stack, left)
    _metrics(metric_kind, metric_par, values, windows, lod, closest, clearance, n_obs, sat, r, rl, v,
             a, fpar[F_DT], lag_buf, stack, left)
    capped = ipar[I_HAS_CAP] == 1 and partial >= fpar[F_CAP]
    return reason, reason >= 0 or done or capped


@kernel(INLINE)
def _advance(state, sat, leader, commands):
    """Step k+1 becomes step k: ``state`` rows 3-4 (and 5 if ``commands``) over rows 0-1 (2),
    ``sat`` row 1 over row 0 (if ``commands``), ``leader`` rows 2-3 over rows 0-1."""
    for i in range(state.shape[1]):
        for d in range(state.shape[2]):
            state[0, i, d] = state[3, i, d]
            state[1, i, d] = state[4, i, d]
            if commands:
                state[2, i, d] = state[5, i, d]
        if commands:
            sat[0, i] = sat[1, i]
    for d in range(leader.shape[1]):
        leader[0, d] = leader[2, d]
        leader[1, d] = leader[3, d]


@kernel(STEP)
def _run(b, gains, tune, switch, term_kind, term_par, term_vec, points, units, arrive, centers,
         radii, check_kind, check_par, metric_kind, metric_par, fpar, ipar, values, windows, settle,
         state, sat, leader, od, odir, passed, strength, pow_work, pow_call, pair_buf, lag_buf,
         stack, left):
    """The step loop in either order; returns (observed steps, index of the failed check or -1).

    ``state`` (6, A, D): positions, velocities, commands at step k, then at
    k+1; ``sat`` (2, A) and ``leader`` (4, D: position, velocity at k, then at
    k+1) likewise.

    Paper order, step k: propagate k -> k+1 with u_k; choose the mode and
    u_{k+1} at k+1; observe k; k+1 becomes k. Standard order, step k:
    (unless k = 0) propagate k-1 -> k with u_{k-1} and k becomes current;
    choose the mode and u_k at k; observe k. Propagation and the context of
    the propagated state are thus written once for both orders.
    """
    paper = ipar[I_ORDER] == ORDER_PAPER
    r, v, a, r_nxt, v_nxt = state[0], state[1], state[2], state[3], state[4]
    rl, vl, rl_nxt, vl_nxt = leader[0], leader[1], leader[2], leader[3]
    c = 1 if paper else 0                  # the step that is controlled: k+1 or k
    n_obs = centers.shape[0]
    dt = fpar[F_DT]
    t = 0 * dt
    lod, lp, closest, clearance = _context(t, r, rl, vl, ipar, fpar, points, units, arrive,
                                           centers, radii, od, odir, passed)
    lod_nxt, lp_nxt, closest_nxt, clearance_nxt = lod, lp, closest, clearance
    avoiding = False
    for step in range(ipar[I_STEPS]):
        if paper or step > 0:
            _propagate(r, v, a, ipar, fpar, r_nxt, v_nxt)
            t_nxt = (step + 1) * dt if paper else step * dt
            lod_nxt, lp_nxt, closest_nxt, clearance_nxt = _context(
                t_nxt, r_nxt, rl_nxt, vl_nxt, ipar, fpar, points, units, arrive, centers, radii,
                od, odir, passed)
            if not paper:
                _advance(state, sat, leader, False)
                lod, lp, closest, clearance, t = lod_nxt, lp_nxt, closest_nxt, clearance_nxt, t_nxt
        avoiding = _schedule(ipar[I_SCHED], avoiding, lod_nxt if paper else lod, switch[b],
                             lp_nxt if paper else lp, fpar[F_HYSTERESIS])
        mode = 1 if avoiding else 0
        _control(b, mode, state[3 * c], state[3 * c + 1], leader[2 * c], leader[2 * c + 1], od,
                 odir, radii, term_kind, term_par, term_vec, gains, tune, ipar, fpar,
                 state[3 * c + 2], sat[c], strength, pow_work, pow_call)
        reason, stop = _observe(t, mode, lp, lod, closest, clearance, r, v, rl, vl, a, sat[0], n_obs,
                                check_kind, check_par, metric_kind, metric_par, fpar, ipar, values,
                                windows, settle, pair_buf, lag_buf, stack, left)
        if stop:
            return step + 1, reason
        if paper:
            _advance(state, sat, leader, True)
            lod, lp, closest, clearance = lod_nxt, lp_nxt, closest_nxt, clearance_nxt
            t = (step + 1) * dt
    return ipar[I_STEPS], -1


@kernel(ONE_RUN)
def _simulate_one(b, positions, velocities, gains, tune, switch, term_kind, term_par, term_vec,
                  points, units, arrive, centers, radii, check_kind, check_par, metric_kind,
                  metric_par, fpar, ipar, out_values, out_ints):
    """Candidate ``b`` from its first step to its stop; writes row ``b`` of the outputs.

    ``out_values[b]``: the settling value, every other metric in order, then
    the settling metric's partial value. ``out_ints[b]``: settled, index of
    the failed check (-1: none), observed steps.
    """
    n_agents, dim = positions.shape[1], positions.shape[2]
    n_metrics = metric_kind.shape[0]
    values = np.empty(n_metrics)
    windows = np.empty(n_metrics)
    _metrics_start(metric_kind, values, windows)
    settle = np.empty(N_S)
    _settling_start(ipar, settle)
    state = np.zeros((6, n_agents, dim))
    state[0] = positions[b]
    state[1] = velocities[b]
    sat = np.zeros((2, n_agents), dtype=np.bool_)
    leader = np.empty((4, dim))
    od, odir, passed, strength, pow_work, pow_call, pair_buf, lag_buf, stack, left = _scratch(
        n_agents, dim, centers.shape[0], term_kind.shape[0])
    steps, reason = _run(b, gains, tune, switch, term_kind, term_par, term_vec, points, units,
                         arrive, centers, radii, check_kind, check_par, metric_kind, metric_par,
                         fpar, ipar, values, windows, settle, state, sat, leader, od, odir, passed,
                         strength, pow_work, pow_call, pair_buf, lag_buf, stack, left)
    settled = settle[S_DONE] != 0.0 and reason < 0
    out_ints[b, O_SETTLED] = 1 if settled else 0
    out_ints[b, O_REASON] = reason
    out_ints[b, O_STEPS] = steps
    out_values[b, 0] = settle[S_VALUE] if settled else np.nan
    for m in range(n_metrics):
        out_values[b, 1 + m] = values[m]
    out_values[b, 1 + n_metrics] = _settling_partial(ipar, settle)
