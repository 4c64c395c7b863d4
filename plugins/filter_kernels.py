"""Kernels of the safety filter (:class:`formation.plugins.filters.CBF`) and of its metrics
(:mod:`formation.plugins.filter_metrics`), on the contract of :mod:`formation.kernels`.

The filter's arithmetic is :mod:`formation.plugins.filter_qp`'s: this module
compiles copies of those plain functions (the same code objects, with a
namespace in which they call each other's compiled copies), so the compiled
backend and the numpy engine run the same operations in the same order.
Importing this module compiles nothing (numba compiles on first call).

:func:`cbf_apply` is step 1 of ``filter_qp.filter_agent`` (is the command
untouched?) written for the step loop, and runs the rest only for an agent
whose command must change:

- each obstacle row of agent ``i`` is computed as ``filter_qp.barrier_rows``
  computes it (its normal, rate, braking barrier, ``cbf_lower_bound``) and
  tested at once, without writing the row matrix;
- a row's bound (``cbf_lower_bound``: a square root and two divisions) is
  computed only when :func:`slack_proven` cannot show, from the bound's
  first operations and the command's L1 norm, that the row holds for the
  command whatever the bound's last bits (most rows of the paper's far-apart
  agents): the barrier, and so the lowest barrier, is always computed;
- each agent pair's row is computed once per step, when the loop calls the
  kernel for agent 0 (:func:`pair_table`; its bound when an agent first
  needs it, :func:`pair_bound`), into a table in ``scratch``: the
  two agents' rows of a pair are exact negatives of each other with the same
  bound and barrier (``x - y == -(y - x)`` and ``(-a) * (-b) == a * b`` in
  floating point), so agent ``j`` reads agent ``i``'s row negated and gets
  ``barrier_rows``' numbers bit for bit. This relies on the loop calling the
  kernel for agents 0, 1, ..., A - 1 in turn with one step's state, as the
  generated loop and the conformance kit (``formation.testing``) do;
- only when a row fails (0.3 % of the agent-steps of the paper's designs) is
  the full problem solved, out of line (:func:`full_problem`): ``barrier_rows``,
  ``facet_rows`` and ``filter_agent_work``, as before.

The generated loop's file name covers this module's source and filter_qp's
(every Python file beside a kernel module is part of it), so an edit of
filter_qp recompiles rather than loads a stale loop.

``CBF.kernel_pack`` packs ``data`` = (facets M, rho, bound, the M x D facet
normals) and asks for :func:`scratch_size` float64 values of ``scratch``,
laid out as G (rows x D), b, shifted, use (rows each), the agent's
clearances (O), u0, out, active, lam (D each), Q, R (D x D each), z, c, r
(D each), rows = O + A - 1 + M; then the pair table, :data:`PAIR_WIDTH`
values per slot ``p * A + q`` (``p < q``): the normal from ``q`` to ``p``
(3), the pair's braking barrier, its bound for agent ``p`` (once known), its
``h`` and ``s``, the bound's ``c`` (:func:`bound_margin`), 1 once the bound is
known (else 0).
"""

from __future__ import annotations

import math
import types

import numpy as np

from formation.kernels import kernel
from formation.kernels.npmath import pairwise_sum

from . import filter_qp

#: data layout: facet count, inner radius, 2-norm bound, then the facets
N_FACETS, RHO, BOUND, FACETS = range(4)
#: values per slot of the pair table: normal (x, y, z), barrier, bound, h, s, the bound's c,
#: whether the bound is known
PAIR_WIDTH = 9

_INLINE = ("braking_barrier", "cbf_lower_bound", "_dot", "barrier_rows", "facet_rows",
           "untouched")
_OUT_OF_LINE = ("solve_qp_work", "_relaxation", "filter_agent_work")


def _compiled_copies() -> dict:
    """filter_qp's functions compiled, calling each other compiled (their globals: filter_qp's,
    with the functions replaced by the copies)."""
    namespace = dict(vars(filter_qp))
    for name in _INLINE + _OUT_OF_LINE:
        fn = getattr(filter_qp, name)
        clone = types.FunctionType(fn.__code__, namespace, name, fn.__defaults__, fn.__closure__)
        clone.__doc__ = fn.__doc__
        namespace[name] = (kernel(clone) if name in _INLINE else kernel(inline="never")(clone))
    return {name: namespace[name] for name in _INLINE + _OUT_OF_LINE}


_COPIES = _compiled_copies()
braking_barrier = _COPIES["braking_barrier"]
cbf_lower_bound = _COPIES["cbf_lower_bound"]
barrier_rows = _COPIES["barrier_rows"]
facet_rows = _COPIES["facet_rows"]
untouched = _COPIES["untouched"]
solve_qp_work = _COPIES["solve_qp_work"]
filter_agent_work = _COPIES["filter_agent_work"]


def scratch_size(agents: int, dim: int, obstacles: int, facets: int) -> int:
    """float64 values of scratch :func:`cbf_apply` uses (see the module docstring)."""
    rows = obstacles + agents - 1 + facets
    return (rows * dim + 4 * rows + obstacles + 7 * dim + 2 * dim * dim
            + PAIR_WIDTH * agents * agents)


@kernel
def pair_table(positions, velocities, dt, gamma, agent_margin, pair_brake, table):
    """Every agent pair's normal, barrier and the start of its bound as ``filter_qp.barrier_rows``
    computes them for the first agent of the pair, into ``table`` (slot ``p * A + q``, ``p < q``:
    normal, barrier, bound (not yet), h, s, the bound's ``c``, whether the bound is known).

    In two passes (normals, rates and distances; then the barriers), so that the pairs' chains
    of square roots and divisions overlap. The bound itself is left to :func:`pair_bound`, for
    the agents whose command :func:`slack_proven` cannot clear without it.
    """
    agents = positions.shape[0]
    three = positions.shape[1] == 3
    for p in range(agents):
        for q in range(p + 1, agents):
            dx = positions[p, 0] - positions[q, 0]
            dy = positions[p, 1] - positions[q, 1]
            squared = 0.0
            squared += dx * dx
            squared += dy * dy
            dz = 0.0
            if three:
                dz = positions[p, 2] - positions[q, 2]
                squared += dz * dz
            distance = math.sqrt(squared)
            nx = ny = nz = 0.0
            if distance > 0.0:
                nx = dx / distance
                ny = dy / distance
                if three:
                    nz = dz / distance
            s = 0.0
            s += nx * (velocities[p, 0] - velocities[q, 0])
            s += ny * (velocities[p, 1] - velocities[q, 1])
            if three:
                s += nz * (velocities[p, 2] - velocities[q, 2])
            k = PAIR_WIDTH * (p * agents + q)
            table[k] = nx
            table[k + 1] = ny
            table[k + 2] = nz
            table[k + 5] = distance - agent_margin
            table[k + 6] = s
    for p in range(agents):
        for q in range(p + 1, agents):
            k = PAIR_WIDTH * (p * agents + q)
            h = table[k + 5]
            s = table[k + 6]
            barrier = braking_barrier(h, s, pair_brake)
            table[k + 3] = barrier
            table[k + 7] = bound_margin(h, s, dt, gamma, barrier)
            table[k + 8] = 0.0


@kernel
def pair_bound(table, k, dt, gamma, pair_brake):
    """The bound of the pair in slot ``k``, as ``barrier_rows`` computes it (computed once)."""
    if table[k + 8] == 0.0:
        table[k + 4] = 0.5 * cbf_lower_bound(table[k + 5], table[k + 6], dt, pair_brake, gamma)
        table[k + 8] = 1.0
    return table[k + 4]


@kernel
def bound_margin(h, s, dt, gamma, barrier):
    """``c`` of ``filter_qp.cbf_lower_bound(h, s, ...)`` (its operations: the same bits), or
    ``nan`` where that takes its other branch (the rate ending non-negative)."""
    target = (1.0 - gamma) * barrier
    at_zero_rate = h + 0.5 * s * dt
    if at_zero_rate < target:
        return math.nan
    return at_zero_rate - target


@kernel
def slack_proven(c, s, dt, brake, times, reach):
    """Whether ``cbf_lower_bound(h, s, dt, brake, gamma)`` is certainly at most
    ``-times * reach`` (a pair's row takes half the bound: ``times`` 2), from its ``c``
    (:func:`bound_margin`) and without its square root and divisions.

    A unit normal's row ``n . u >= b`` then holds for every command of L1 norm ``reach`` (and
    for the command clipped). The bound is ``(lower - s) / dt`` with ``-lower`` the positive root
    of ``w^2 + brake dt w = 2 brake c``, so ``-lower >= y`` exactly when
    ``2 brake c >= y (y + brake dt)``; the tolerances (1e-8 relative) cover the rounding of
    the bound's last operations and a normal's components off 1 by rounding. ``nan`` (either
    branch or input): not proven.
    """
    need = times * reach * dt * (1.0 + 1e-8)
    y = need - s + 1e-8 * (need + abs(s))
    if y <= 0.0:
        return c >= 0.0
    return 2.0 * brake * c >= y * (y + brake * dt) * (1.0 + 1e-8)


@kernel
def cbf_apply(i, data, tune, dt, positions, velocities, obstacle_distance, obstacle_direction,
              obstacle_radius, scratch, ax, ay, az):
    """Agent ``i``'s filtered command from its nominal ``(ax, ay, az)``, as ``CBF.filter`` computes
    it: ``(fx, fy, fz, infeasibility, lowest barrier)``.

    Called for agents 0, 1, ... in turn with one step's state (the pair
    table is filled at agent 0; see the module docstring). A row's bound is
    computed only where :func:`slack_proven` cannot show the row holds.
    """
    agents = positions.shape[0]
    three = positions.shape[1] == 3
    obstacles = obstacle_distance.shape[0]
    gamma = tune[0]
    brake = tune[3] * data[RHO]
    # step 1 of filter_agent (untouched): the clip's scale, then every barrier row, with
    # barrier_rows' and untouched's operations in their order
    norm = 0.0
    norm += ax * ax
    norm += ay * ay
    reach = abs(ax) + abs(ay)
    if three:
        norm += az * az
        reach += abs(az)
    norm = math.sqrt(norm)
    bound = data[BOUND]
    scale = bound / norm if norm > bound else 1.0
    lowest = math.inf
    meets = True
    vx = velocities[i, 0]
    vy = velocities[i, 1]
    vz = velocities[i, 2] if three else 0.0
    for o in range(obstacles):
        nx = obstacle_direction[o, i, 0]
        ny = obstacle_direction[o, i, 1]
        s = 0.0
        s += nx * vx
        s += ny * vy
        if three:
            s += obstacle_direction[o, i, 2] * vz
        h = (obstacle_distance[o, i] - obstacle_radius[o]) - tune[1]
        barrier = braking_barrier(h, s, brake)
        if barrier < lowest:
            lowest = barrier
        if meets and not slack_proven(bound_margin(h, s, dt, gamma, barrier), s, dt, brake, 1.0,
                                      reach):
            value = 0.0
            value += nx * ax
            value += ny * ay
            if three:
                value += obstacle_direction[o, i, 2] * az
            b = cbf_lower_bound(h, s, dt, brake, gamma)
            if value < b or value * scale < b:
                meets = False
    table = scratch[scratch.shape[0] - PAIR_WIDTH * agents * agents:]
    pair_brake = 2.0 * brake
    if i == 0:
        pair_table(positions, velocities, dt, gamma, tune[2], pair_brake, table)
    if meets:
        for j in range(agents):
            if j == i:
                continue
            k = PAIR_WIDTH * (min(i, j) * agents + max(i, j))
            barrier = table[k + 3]
            if barrier < lowest:
                lowest = barrier
            if slack_proven(table[k + 7], table[k + 6], dt, pair_brake, 2.0, reach):
                continue
            if i < j:            # the pair's row as the table holds it
                value = 0.0
                value += table[k] * ax
                value += table[k + 1] * ay
                if three:
                    value += table[k + 2] * az
            else:                # agent j's row, negated
                value = 0.0
                value += -table[k] * ax
                value += -table[k + 1] * ay
                if three:
                    value += -table[k + 2] * az
            b = pair_bound(table, k, dt, gamma, pair_brake)
            if value < b or value * scale < b:
                meets = False
        if meets:
            return ax, ay, az, 0.0, lowest
    return full_problem(i, data, tune, dt, positions, velocities, obstacle_distance,
                        obstacle_direction, obstacle_radius, scratch, ax, ay, az)


@kernel(inline="never")
def full_problem(i, data, tune, dt, positions, velocities, obstacle_distance, obstacle_direction,
                 obstacle_radius, scratch, ax, ay, az):
    """:func:`cbf_apply` for an agent whose command must change: its rows written out, then
    ``filter_agent_work`` (compiled out of line: it runs for few agents)."""
    agents = positions.shape[0]
    dim = positions.shape[1]
    obstacles = obstacle_distance.shape[0]
    n_facets = int(data[N_FACETS])
    rho = data[RHO]
    bound = data[BOUND]
    gamma = tune[0]
    brake = tune[3] * rho
    rows = obstacles + agents - 1 + n_facets
    at = 0
    G = scratch[at:at + rows * dim].reshape((rows, dim))
    at += rows * dim
    b = scratch[at:at + rows]
    at += rows
    shifted = scratch[at:at + rows]
    at += rows
    use = scratch[at:at + rows]
    at += rows
    clearance = scratch[at:at + obstacles]
    at += obstacles
    u0 = scratch[at:at + dim]
    out = scratch[at + dim:at + 2 * dim]
    active = scratch[at + 2 * dim:at + 3 * dim]
    lam = scratch[at + 3 * dim:at + 4 * dim]
    at += 4 * dim
    Q = scratch[at:at + dim * dim].reshape((dim, dim))
    R = scratch[at + dim * dim:at + 2 * dim * dim].reshape((dim, dim))
    at += 2 * dim * dim
    z = scratch[at:at + dim]
    c = scratch[at + dim:at + 2 * dim]
    r = scratch[at + 2 * dim:at + 3 * dim]
    for o in range(obstacles):
        clearance[o] = obstacle_distance[o, i] - obstacle_radius[o]
    u0[0] = ax
    u0[1] = ay
    if dim == 3:
        u0[2] = az
    n_obs, n_pairs, lowest = barrier_rows(i, positions, velocities, clearance,
                                          obstacle_direction[:, i, :], dt, gamma, tune[1],
                                          tune[2], brake, G, b)
    facets = data[FACETS:FACETS + n_facets * dim].reshape((n_facets, dim))
    facet_rows(facets, rho, G, b, n_obs + n_pairs)
    status, infeasibility = filter_agent_work(u0, G, b, n_obs, n_pairs, bound, out, use, shifted,
                                              active, lam, Q, R, z, c, r)
    fz = out[2] if dim == 3 else az
    return out[0], out[1], fz, infeasibility, lowest


# -- the metrics (state[0] the value; the mean change keeps its sum and count in state[1:3]) --

@kernel
def start_nan(data, tune, state):
    state[0] = np.nan


@kernel
def value(data, tune, state):
    return state[0]


@kernel
def min_barrier_update(data, tune, state, barrier):
    """``np.fmin(value, barrier)``: nan only while every barrier seen is nan."""
    if state[0] != state[0] or barrier < state[0]:
        if barrier == barrier:
            state[0] = barrier


@kernel
def active_steps_update(data, tune, state, filter_active):
    hit = False
    for i in range(filter_active.shape[0]):
        hit |= filter_active[i] != 0.0
    if hit:
        state[0] += 1.0


@kernel
def infeasible_steps_update(data, tune, state, filter_infeasibility):
    hit = False
    for i in range(filter_infeasibility.shape[0]):
        hit |= filter_infeasibility[i] > 0.0
    if hit:
        state[0] += 1.0


@kernel
def _fold_peak(peak, values):
    """``np.maximum(peak, np.max(values))`` as one fold from ``peak`` (nan-propagating; ties keep
    the earlier value, as ``np.maximum`` and ``np.max`` do)."""
    for i in range(values.shape[0]):
        v = values[i]
        if v > peak or v != v:
            peak = v
    return np.nan if peak != peak else peak


@kernel
def peak_infeasibility_update(data, tune, state, filter_infeasibility):
    state[0] = _fold_peak(state[0], filter_infeasibility)


@kernel
def peak_change_update(data, tune, state, filter_change):
    state[0] = _fold_peak(state[0], filter_change)


@kernel
def mean_change_update(data, tune, state, filter_change, filter_active, sum_workspace):
    """``sum += np.sum(change)``, ``count += np.sum(active)``, ``value = sum / count`` once
    ``count > 0`` (numpy's summation order: below 8 values, one pass from 0.0)."""
    n = filter_change.shape[0]
    count = 0.0
    if n < 8:
        total = 0.0
        for i in range(n):
            total += filter_change[i]
            count += filter_active[i]
    else:
        total = pairwise_sum(filter_change, 0, n, sum_workspace)
        for i in range(n):
            count += filter_active[i]
    state[1] += 0.0 + total
    state[2] += count
    if state[2] > 0.0:
        state[0] = state[1] / state[2]
