"""The safety filter's per-agent problem: its constraints and its small QP, as plain functions.

Everything here works on Python floats, ints and 1-D / 2-D float64 numpy
arrays, with fixed-bound loops, no exceptions and no Python objects, so that
``numba.njit`` compiles every function unchanged (nopython mode) and the
compiled kernel gives the numbers of :class:`formation.plugins.filters.CBF`'s
numpy method bit for bit: that method loops over candidates and agents and
calls these same functions. Nothing here is decorated: the filter's kernel
(:mod:`formation.plugins.filter_kernels`) compiles copies of them that call
each other compiled. The ``*_work`` functions take their working memory as
arguments and allocate nothing (the compiled step loop has no allocator);
:func:`solve_qp` and :func:`filter_agent` allocate it and call them.

The problem of one agent ``i`` (see ``docs/safety.md``)::

    minimise   |u - u_nom|^2
    subject to n_o . u >= a_o              for each obstacle o     (priority 1)
               n_ij . u >= a_ij / 2        for each other agent j  (priority 2)
               p_k . u <= rho              for each facet k of the acceleration polytope (hard)

with unit normals, so every violation is in m/s^2. Rows are stored as
``G[j] . u >= b[j]``: obstacles first, then pairs, then the facets.
"""

from __future__ import annotations

import functools
import math

import numpy as np

#: a constraint direction whose part outside the active constraints' span is below this
#: (squared, for unit normals) is taken as dependent on them
DEPENDENT = 1e-14
#: bisection steps when relaxing constraints that cannot all be met (2^-40 of the range)
BISECTIONS = 40


def braking_barrier(h, s, brake):
    """``h - max(0, -s)^2 / (2 brake)``: the distance left once braking at ``brake`` has stopped the approach.

    Parameters
    ----------
    h : float
        Linear barrier value (m): signed distance to the inflated half-plane.
    s : float
        Its rate (m/s): the velocity along the half-plane's normal.
    brake : float
        Braking budget along the normal (m/s^2), > 0.
    """
    if s < 0.0:
        return h - s * s / (2.0 * brake)
    return h


def cbf_lower_bound(h, s, dt, brake, gamma):
    """Smallest normal acceleration ``a`` (held over ``dt``) with ``B(k+1) >= (1 - gamma) B(k)``.

    ``B`` is :func:`braking_barrier`; with ``a`` held over the step the
    barrier and its rate move exactly as ``h' = h + s dt + a dt^2 / 2`` and
    ``s' = s + a dt``, and ``B(h', s')`` strictly increases with ``a``, so the
    condition is exactly ``a >= a_min``, which this returns. ``a = brake``
    always meets it when ``B(k) >= 0`` (the barrier does not decrease while
    braking at the budget).
    """
    target = (1.0 - gamma) * braking_barrier(h, s, brake)
    # at a0 = -s / dt the rate reaches zero at the end of the step; there B = h + s dt / 2
    at_zero_rate = h + 0.5 * s * dt
    if at_zero_rate < target:
        # the rate ends non-negative: B(k+1) = h(k+1)
        return 2.0 * (target - h - s * dt) / (dt * dt)
    # the rate ends negative, w = s + a dt <= 0: w^2 - brake dt w - 2 brake C <= 0, C >= 0;
    # the smaller root, written without cancellation
    c = at_zero_rate - target
    upper = 0.5 * (brake * dt + math.sqrt(brake * brake * dt * dt + 8.0 * brake * c))
    lower = -2.0 * brake * c / upper
    return (lower - s) / dt


def build_rows(i, positions, velocities, clearance, direction, dt, gamma, obstacle_margin,
               agent_margin, brake, facets, rho, G, b):
    """Fill the constraint rows of agent ``i``; return ``(obstacles, pairs, lowest barrier)``.

    :func:`barrier_rows`, then :func:`facet_rows` after them.

    Parameters
    ----------
    i : int
        The agent.
    positions, velocities : ndarray, shape (A, D)
        Every agent of the candidate.
    clearance : ndarray, shape (O,)
        Agent ``i``'s distance to each obstacle's surface (m).
    direction : ndarray, shape (O, D)
        Unit direction from each obstacle's core towards agent ``i`` (the
        surface's outward normal at the closest point for a convex obstacle).
    dt, gamma, obstacle_margin, agent_margin, brake : float
        Step (s), decay rate (-), margins (m), braking budget per agent (m/s^2).
    facets : ndarray, shape (M, D)
        Unit outward normals of the acceleration polytope ``facets . u <= rho``.
    rho : float
        Its inner radius (m/s^2).
    G : ndarray, shape (O + A - 1 + M, D)
        Rows, written: ``G[j] . u >= b[j]``.
    b : ndarray, shape (O + A - 1 + M,)

    Returns
    -------
    obstacles, pairs : int
        Row counts (``O`` and ``A - 1``); the facets follow.
    lowest : float
        The smallest braking barrier of agent ``i`` (obstacles and pairs), m;
        ``inf`` with neither.
    """
    obstacles, pairs, lowest = barrier_rows(i, positions, velocities, clearance, direction, dt,
                                            gamma, obstacle_margin, agent_margin, brake, G, b)
    facet_rows(facets, rho, G, b, obstacles + pairs)
    return obstacles, pairs, lowest


def barrier_rows(i, positions, velocities, clearance, direction, dt, gamma, obstacle_margin,
                 agent_margin, brake, G, b):
    """The obstacle and pair rows of :func:`build_rows` (rows ``[0, O + A - 1)``), same return."""
    agents = positions.shape[0]
    dim = positions.shape[1]
    obstacles = clearance.shape[0]
    lowest = math.inf
    row = 0
    for o in range(obstacles):
        s = 0.0
        for d in range(dim):
            G[row, d] = direction[o, d]
            s += direction[o, d] * velocities[i, d]
        h = clearance[o] - obstacle_margin
        barrier = braking_barrier(h, s, brake)
        if barrier < lowest:
            lowest = barrier
        b[row] = cbf_lower_bound(h, s, dt, brake, gamma)
        row += 1
    for j in range(agents):
        if j == i:
            continue
        squared = 0.0
        for d in range(dim):
            offset = positions[i, d] - positions[j, d]
            squared += offset * offset
        distance = math.sqrt(squared)
        s = 0.0
        for d in range(dim):
            n = (positions[i, d] - positions[j, d]) / distance if distance > 0.0 else 0.0
            G[row, d] = n
            s += n * (velocities[i, d] - velocities[j, d])
        h = distance - agent_margin
        # the pair brakes at both agents' budgets; each agent takes half of the requirement
        barrier = braking_barrier(h, s, 2.0 * brake)
        if barrier < lowest:
            lowest = barrier
        b[row] = 0.5 * cbf_lower_bound(h, s, dt, 2.0 * brake, gamma)
        row += 1
    return obstacles, agents - 1, lowest


def facet_rows(facets, rho, G, b, row):
    """The polytope's rows ``-facets[k] . u >= -rho`` from row ``row`` on."""
    for k in range(facets.shape[0]):
        for d in range(facets.shape[1]):
            G[row, d] = -facets[k, d]
        b[row] = -rho
        row += 1


def _dot(G, j, x):
    total = 0.0
    for d in range(x.shape[0]):
        total += G[j, d] * x[d]
    return total


def solve_qp(G, b, use, u0, x, active, lam, Q, R):
    """:func:`solve_qp_work` with its three vectors of working memory allocated here."""
    dim = x.shape[0]
    return solve_qp_work(G, b, use, u0, x, active, lam, Q, R, np.empty(dim), np.empty(dim),
                         np.empty(dim))


def solve_qp_work(G, b, use, u0, x, active, lam, Q, R, z, c, r):
    """``min |x - u0|^2 subject to ``G[j] . x >= b[j]`` for the rows with ``use[j]``.

    The dual active-set method of Goldfarb and Idnani (1983) for an identity
    Hessian: start from ``u0``, add the most violated row, move along its
    direction projected off the active rows while the active multipliers
    stay non-negative (dropping the one that reaches zero first), until no
    row is violated. The active rows stay linearly independent (at most
    ``D``), re-orthonormalised from scratch at each step (``D <= 3``).

    Parameters
    ----------
    G : ndarray, shape (m, D)
        Row normals (unit length: the tolerance is in the rows' units).
    b : ndarray, shape (m,)
    use : ndarray of bool or float64, shape (m,)
        Which rows take part (true or non-zero).
    u0 : ndarray, shape (D,)
    x : ndarray, shape (D,)
        The solution, written.
    active : ndarray of int64 or float64, shape (D,); lam : ndarray, shape (D,); Q, R : ndarray, shape (D, D)
        Work arrays (``active`` holds row indices: whole numbers in a float64 array).
    z, c, r : ndarray, shape (D,)
        Work arrays.

    Returns
    -------
    status : int
        0 solved, 1 infeasible (the rows cannot all hold), 2 iteration cap
        (not seen in practice; ``x`` is then the last iterate).
    """
    m = G.shape[0]
    dim = x.shape[0]
    for d in range(dim):
        x[d] = u0[d]
    count = 0
    for _ in range(4 * m + 8):
        # step 1: the most violated row not yet active
        p = -1
        worst = -1e-12
        for j in range(m):
            if not use[j]:
                continue
            taken = False
            for k in range(count):
                if active[k] == j:
                    taken = True
            if taken:
                continue
            slack = _dot(G, j, x) - b[j]
            if slack < worst:
                worst = slack
                p = j
        if p < 0:
            return 0
        lam_p = 0.0
        added = False
        for _inner in range(dim + 2):
            # orthonormal basis of the active rows (modified Gram-Schmidt), R upper triangular
            for k in range(count):
                for d in range(dim):
                    Q[k, d] = G[int(active[k]), d]
                for l in range(k):
                    proj = 0.0
                    for d in range(dim):
                        proj += Q[l, d] * Q[k, d]
                    R[l, k] = proj
                    for d in range(dim):
                        Q[k, d] -= proj * Q[l, d]
                norm = 0.0
                for d in range(dim):
                    norm += Q[k, d] * Q[k, d]
                norm = math.sqrt(norm)
                R[k, k] = norm
                for d in range(dim):
                    Q[k, d] /= norm
            # z: the new row's direction off the active span; r: its coefficients on the active rows
            for d in range(dim):
                z[d] = G[p, d]
            for k in range(count):
                proj = 0.0
                for d in range(dim):
                    proj += Q[k, d] * z[d]
                c[k] = proj
                for d in range(dim):
                    z[d] -= proj * Q[k, d]
            for k in range(count - 1, -1, -1):
                total = c[k]
                for l in range(k + 1, count):
                    total -= R[k, l] * r[l]
                r[k] = total / R[k, k]
            zz = 0.0
            for d in range(dim):
                zz += z[d] * z[d]
            # the dual step's limit: the first active multiplier to reach zero
            t1 = math.inf
            drop = -1
            for k in range(count):
                if r[k] > 0.0:
                    ratio = lam[k] / r[k]
                    if ratio < t1:
                        t1 = ratio
                        drop = k
            if zz <= DEPENDENT:
                if drop < 0:
                    return 1
                step = t1
            else:
                t2 = (b[p] - _dot(G, p, x)) / zz
                step = t2 if t2 <= t1 else t1
                for d in range(dim):
                    x[d] += step * z[d]
                if t2 <= t1:
                    for k in range(count):
                        lam[k] -= step * r[k]
                    active[count] = p
                    lam[count] = lam_p + step
                    count += 1
                    added = True
                    break
            for k in range(count):
                lam[k] -= step * r[k]
            lam_p += step
            # drop the blocking row
            for k in range(drop, count - 1):
                active[k] = active[k + 1]
                lam[k] = lam[k + 1]
            count -= 1
        if not added:
            return 2
    return 2


def _relaxation(G, b, shifted, use, first, last, u0, x, active, lam, Q, R, z, c, r, high):
    """Smallest ``t`` in ``[0, high]`` (to ``2^-40 high``) for which rows ``[first, last)`` relaxed by ``t`` can hold.

    ``shifted`` is ``b`` with those rows lowered by the returned ``t`` on return.
    """
    low = 0.0
    for _ in range(BISECTIONS):
        middle = 0.5 * (low + high)
        for j in range(first, last):
            shifted[j] = b[j] - middle
        if solve_qp_work(G, shifted, use, u0, x, active, lam, Q, R, z, c, r) == 0:
            high = middle
        else:
            low = middle
    for j in range(first, last):
        shifted[j] = b[j] - high
    return high


def filter_agent(u0, G, b, obstacles, pairs, max_acceleration, out):
    """:func:`filter_agent_work` with its working memory allocated here (same arguments, same return)."""
    m = G.shape[0]
    dim = u0.shape[0]
    return filter_agent_work(u0, G, b, obstacles, pairs, max_acceleration, out, np.empty(m),
                             np.empty(m), np.empty(dim), np.empty(dim), np.empty((dim, dim)),
                             np.empty((dim, dim)), np.empty(dim), np.empty(dim), np.empty(dim))


def untouched(u0, G, b, barriers, max_acceleration):
    """Step 1 of :func:`filter_agent_work`: whether ``u0``, and ``u0`` clipped to the 2-norm
    ``max_acceleration``, meet the first ``barriers`` rows; and the clip's scale."""
    dim = u0.shape[0]
    norm = 0.0
    for d in range(dim):
        norm += u0[d] * u0[d]
    norm = math.sqrt(norm)
    scale = max_acceleration / norm if norm > max_acceleration else 1.0
    meets = True
    for j in range(barriers):
        value = _dot(G, j, u0)
        if value < b[j] or value * scale < b[j]:
            meets = False
            break
    return meets, scale


def filter_agent_work(u0, G, b, obstacles, pairs, max_acceleration, out, use, shifted, active,
                      lam, Q, R, z, c, r):
    """Filter one agent's command: the safe command nearest ``u0``, in priority order.

    1. If ``u0`` meets every barrier row, and so does ``u0`` clipped to the
       2-norm ``max_acceleration`` (what a norm clip after the filter makes of
       it), ``u0`` is returned untouched.
    2. Otherwise the QP with every row (barriers and the acceleration
       polytope) is solved.
    3. If that is infeasible, the pair rows are dropped; if the obstacle rows
       and the polytope can hold, the pair rows are put back relaxed by the
       smallest common amount ``t_p`` that makes the whole problem feasible.
       If even the obstacle rows cannot hold within the polytope, they are
       relaxed by their smallest common ``t_o`` first, then the pairs as
       before. The polytope (the actuators' bound) is never relaxed.

    Parameters
    ----------
    u0 : ndarray, shape (D,)
        Nominal command (the controller terms' sum), m/s^2.
    G, b : ndarray
        Rows from :func:`build_rows`.
    obstacles, pairs : int
        Row counts of the first two blocks.
    max_acceleration : float
        The 2-norm bound the limits clip to (for step 1).
    out : ndarray, shape (D,)
        The filtered command, written.
    use, shifted : ndarray, shape (m,); active, lam : ndarray, shape (D,); Q, R : ndarray, shape (D, D); z, c, r : ndarray, shape (D,)
        Working memory, float64 (no values kept): nothing here allocates.

    Returns
    -------
    status : int
        0 untouched, 1 changed (feasible), 2 changed with relaxed rows
        (infeasible), 3 iteration cap of the solver (``out`` is the clipped
        ``u0``).
    infeasibility : float
        Largest violation of a barrier row by ``out``, m/s^2 (0 unless status 2 or 3).
    """
    m = G.shape[0]
    dim = u0.shape[0]
    barriers = obstacles + pairs
    # 1. untouched when the command, and its clipped self, meet every barrier row
    meets, scale = untouched(u0, G, b, barriers, max_acceleration)
    if meets:
        for d in range(dim):
            out[d] = u0[d]
        return 0, 0.0
    for j in range(m):
        use[j] = 1.0
    for k in range(dim):
        active[k] = 0.0
        lam[k] = 0.0
        for d in range(dim):
            Q[k, d] = 0.0
            R[k, d] = 0.0
    # 2. every row
    status = solve_qp_work(G, b, use, u0, out, active, lam, Q, R, z, c, r)
    if status == 0:
        return 1, 0.0
    # 3. priorities: the obstacles (relaxed if they must be), then the pairs (relaxed if they must be)
    for j in range(m):
        shifted[j] = b[j]
    for j in range(obstacles, barriers):
        use[j] = 0.0
    if solve_qp_work(G, shifted, use, u0, out, active, lam, Q, R, z, c, r) != 0:
        high = 0.0
        for j in range(obstacles):
            if b[j] > high:
                high = b[j]       # u = 0 meets every obstacle row relaxed by max(b)
        _relaxation(G, b, shifted, use, 0, obstacles, u0, out, active, lam, Q, R, z, c, r, high)
        status = solve_qp_work(G, shifted, use, u0, out, active, lam, Q, R, z, c, r)
    else:
        status = 0
    if status == 0 and pairs > 0:
        high = 0.0
        for j in range(obstacles, barriers):
            excess = b[j] - _dot(G, j, out)
            if excess > high:
                high = excess     # the obstacle-stage solution meets the pair rows relaxed by this
        for j in range(obstacles, barriers):
            use[j] = 1.0
        _relaxation(G, b, shifted, use, obstacles, barriers, u0, out, active, lam, Q, R, z, c, r,
                    high)
        status = solve_qp_work(G, shifted, use, u0, out, active, lam, Q, R, z, c, r)
    if status != 0:
        for d in range(dim):
            out[d] = u0[d] * scale
    infeasibility = 0.0
    for j in range(barriers):
        excess = b[j] - _dot(G, j, out)
        if excess > infeasibility:
            infeasibility = excess
    return (2 if status == 0 else 3), infeasibility


def polytope(dim, max_acceleration, sides=16):
    """Facet normals ``(M, D)`` and inner radius of a polytope inside the ball of ``max_acceleration``.

    2-D: the regular ``sides``-gon inscribed in the circle (inner radius
    ``max_acceleration cos(pi / sides)``, 98.1 % of the bound for 16 sides).
    3-D: the 26 directions of a cube's faces, edges and corners, scaled so
    that every vertex lies on the sphere (``sides`` is not used). Not used
    in the per-step loop (called once when the filter is built); the
    normals are read-only.
    """
    normals, inner = _unit_polytope(int(dim), int(sides) if dim == 2 else 0)
    return normals, max_acceleration * inner


@functools.cache
def _unit_polytope(dim, sides):
    if dim == 2:
        angles = 2.0 * np.pi * np.arange(sides) / sides
        normals = np.stack([np.cos(angles), np.sin(angles)], axis=1)
        inner = math.cos(math.pi / sides)
    else:
        grid = np.array([(a, b_, c) for a in (-1, 0, 1) for b_ in (-1, 0, 1) for c in (-1, 0, 1)
                         if (a, b_, c) != (0, 0, 0)], dtype=np.float64)
        normals = grid / np.linalg.norm(grid, axis=1)[:, None]
        inner = 1.0 / _circumradius(normals)
    normals.setflags(write=False)
    return normals, inner


def _circumradius(normals):
    """Largest vertex norm of ``{u : normals . u <= 1}`` (3-D, bounded), by enumerating facet triples."""
    from itertools import combinations

    best = 0.0
    for trio in combinations(range(len(normals)), 3):
        A = normals[list(trio)]
        if abs(np.linalg.det(A)) < 1e-9:
            continue
        vertex = np.linalg.solve(A, np.ones(3))
        if np.all(normals @ vertex <= 1.0 + 1e-9):
            best = max(best, float(np.linalg.norm(vertex)))
    return best
