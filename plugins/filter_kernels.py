"""Kernels of the safety filter (:class:`formation.plugins.filters.CBF`) and of its metrics
(:mod:`formation.plugins.filter_metrics`), on the contract of :mod:`formation.kernels`.

The filter's arithmetic is :mod:`formation.plugins.filter_qp`'s: this module
compiles copies of those plain functions (the same code objects, with a
namespace in which they call each other's compiled copies), so the compiled
backend and the numpy engine run the same operations in the same order.
The small, scalar ones are inlined into the step loop; the QP and its
relaxation, which run only for the agents whose command must change, are
compiled once out of line. Importing this module compiles nothing (numba
compiles on first call).

The generated loop's file name covers this module's source and filter_qp's
(every Python file beside a kernel module is part of it), so an edit of
filter_qp recompiles rather than loads a stale loop.

``CBF.kernel_pack`` packs ``data`` = (facets M, rho, bound, the M x D facet
normals) and asks for ``scratch`` (float64) laid out as G (rows x D), b,
shifted, use (rows each), the agent's clearances (O), u0, out, active, lam
(D each), Q, R (D x D each), z, c, r (D each), rows = O + A - 1 + M.
"""

from __future__ import annotations

import types

import numpy as np

from formation.kernels import kernel
from formation.kernels.npmath import nan_max, pairwise_sum

from . import filter_qp

#: data layout: facet count, inner radius, 2-norm bound, then the facets
N_FACETS, RHO, BOUND, FACETS = range(4)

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
    return rows * dim + 4 * rows + obstacles + 7 * dim + 2 * dim * dim


@kernel
def cbf_apply(i, data, tune, dt, positions, velocities, obstacle_distance, obstacle_direction,
              obstacle_radius, scratch, ax, ay, az):
    """Agent ``i``'s filtered command from its nominal ``(ax, ay, az)``, as ``CBF.filter`` computes
    it: ``(fx, fy, fz, infeasibility, lowest barrier)``."""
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
    for o in range(obstacles):
        clearance[o] = obstacle_distance[o, i] - obstacle_radius[o]
    u0[0] = ax
    u0[1] = ay
    if dim == 3:
        u0[2] = az
    n_obs, n_pairs, lowest = barrier_rows(i, positions, velocities, clearance,
                                          obstacle_direction[:, i, :], dt, gamma, tune[1],
                                          tune[2], brake, G, b)
    meets, scale = untouched(u0, G, b, n_obs + n_pairs, bound)
    if meets:
        return ax, ay, az, 0.0, lowest
    # only for the agents whose command changes (a reshape is not free)
    Q = scratch[at:at + dim * dim].reshape((dim, dim))
    R = scratch[at + dim * dim:at + 2 * dim * dim].reshape((dim, dim))
    at += 2 * dim * dim
    z = scratch[at:at + dim]
    c = scratch[at + dim:at + 2 * dim]
    r = scratch[at + 2 * dim:at + 3 * dim]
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
    for i in range(filter_active.shape[0]):
        if filter_active[i] != 0.0:
            state[0] += 1.0
            return


@kernel
def infeasible_steps_update(data, tune, state, filter_infeasibility):
    for i in range(filter_infeasibility.shape[0]):
        if filter_infeasibility[i] > 0.0:
            state[0] += 1.0
            return


@kernel
def _peak(values):
    """``np.max(values)`` (nan-propagating); ``values`` not empty."""
    peak = values[0]
    for i in range(1, values.shape[0]):
        peak = nan_max(peak, values[i])
    return peak


@kernel
def peak_infeasibility_update(data, tune, state, filter_infeasibility):
    if filter_infeasibility.shape[0]:
        state[0] = nan_max(state[0], _peak(filter_infeasibility))


@kernel
def peak_change_update(data, tune, state, filter_change):
    if filter_change.shape[0]:
        state[0] = nan_max(state[0], _peak(filter_change))


@kernel
def mean_change_update(data, tune, state, filter_change, filter_active, sum_workspace):
    """``sum += np.sum(change)``, ``count += np.sum(active)``, ``value = sum / count`` once
    ``count > 0`` (numpy's summation order)."""
    n = filter_change.shape[0]
    state[1] += 0.0 + pairwise_sum(filter_change, 0, n, sum_workspace)
    count = 0.0
    for i in range(n):
        count += filter_active[i]
    state[2] += count
    if state[2] > 0.0:
        state[0] = state[1] / state[2]
