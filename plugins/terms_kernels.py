"""Kernels of the built-in controller terms (:mod:`formation.plugins.terms`,
:mod:`formation.plugins.formation_terms`), on the contract of :mod:`formation.kernels`.

Each ``accelerate`` returns agent ``i``'s contribution ``(x, y, z)`` (``z``
unused in 2-D) in the numpy method's order of operations, so that results
are bit-identical: sums over ``j`` in ascending order with ``j == i``
included (the ``inf`` diagonal), ``array ** p`` through numpy's own loop.
"""

from __future__ import annotations

import math

import numpy as np

from formation.kernels import kernel
from formation.kernels.neighbours import build_cells, candidates_at, gather_cells
from formation.kernels.npmath import array_power, whole_power_of


@kernel
def prepare_cells(data, tune, positions, scratch):
    """Once a step, for a term with a range: the cell list of :mod:`formation.kernels.neighbours`
    (``data`` = (range^2, cell width, fewest agents for a grid); no scratch without a range)."""
    if scratch.shape[0] > 0:
        build_cells(positions, data[1], scratch, 0, data[2])


@kernel
def _push(unit, i, j, r, three, reach2):
    """Pair ``(i, j)``'s repulsion ``(x, y, z)`` and whether it counts (within ``reach2``)."""
    dx = r[i, 0] - r[j, 0]
    dy = r[i, 1] - r[j, 1]
    dz = r[i, 2] - r[j, 2] if three else 0.0
    if j == i:                          # (r_i - r_i) / inf, as numpy does
        d2 = np.inf
    else:
        d2 = 0.0
        d2 += dx * dx
        d2 += dy * dy
        if three:
            d2 += dz * dz
    if d2 > reach2:                     # beyond the range (an agent and itself too): exactly 0
        return 0.0, 0.0, 0.0, False
    if unit:
        d2 = math.sqrt(d2)
    return dx / d2, dy / d2, dz / d2, True


@kernel
def _repulsion(unit, gain, i, r, reach2, scratch):
    """Inverse-distance (or unit-vector) repulsion of agent ``i`` from every other agent
    within ``sqrt(reach2)`` (``inf``: all): over the cell list's candidates when it was
    built, else over every ``j``; in ascending ``j`` either way."""
    three = r.shape[1] == 3
    px = py = pz = 0.0
    listed = scratch.shape[0] > 0 and scratch[0] != 0.0
    count = gather_cells(i, r, scratch, 0) if listed else r.shape[0]
    at = candidates_at(scratch, 0, r.shape[0], r.shape[1]) if listed else 0
    for n in range(count):
        j = int(scratch[at + n]) if listed else n
        x, y, z, counted = _push(unit, i, j, r, three, reach2)
        if counted:
            px += x
            py += y
            if three:
                pz += z
    return gain * px, gain * py, gain * pz


@kernel
def inverse_distance(i, gain, data, tune, positions, scratch):
    """:class:`InverseDistanceRepulsion`: ``gain sum_j (r_i - r_j) / |r_i - r_j|^2``."""
    return _repulsion(False, gain, i, positions, data[0], scratch)


@kernel
def unit_vector(i, gain, data, tune, positions, scratch):
    """:class:`UnitVectorRepulsion`: ``gain sum_j (r_i - r_j) / |r_i - r_j|``."""
    return _repulsion(True, gain, i, positions, data[0], scratch)


@kernel
def _within(i, j, r, three, reach2):
    """Whether pair ``(i, j)``, ``j != i``, lies within ``reach2``."""
    dx = r[i, 0] - r[j, 0]
    dy = r[i, 1] - r[j, 1]
    d2 = 0.0
    d2 += dx * dx
    d2 += dy * dy
    if three:
        dz = r[i, 2] - r[j, 2]
        d2 += dz * dz
    return not d2 > reach2


@kernel
def consensus(i, gain, data, tune, positions, velocities, scratch):
    """:class:`VelocityConsensus`: ``-gain sum_j (v_i - v_j)`` over the pairs within range."""
    v, r, reach2 = velocities, positions, data[0]
    three = v.shape[1] == 3
    vx, vy = v[i, 0], v[i, 1]
    vz = v[i, 2] if three else 0.0
    px = py = pz = 0.0
    ranged = reach2 < np.inf
    listed = scratch.shape[0] > 0 and scratch[0] != 0.0
    count = gather_cells(i, r, scratch, 0) if listed else v.shape[0]
    at = candidates_at(scratch, 0, r.shape[0], r.shape[1]) if listed else 0
    for n in range(count):
        j = int(scratch[at + n]) if listed else n
        if ranged and (j == i or not _within(i, j, r, three, reach2)):
            continue
        px += vx - v[j, 0]
        py += vy - v[j, 1]
        if three:
            pz += vz - v[j, 2]
    return -gain * px, -gain * py, -gain * pz


@kernel
def leader_offset(i, positions, leader_position):
    """``r_i - r_l`` (three components, 0 for z in 2-D) and its norm, in the numpy context's
    order of operations."""
    r, rl = positions, leader_position
    three = r.shape[1] == 3
    ox = r[i, 0] - rl[0]
    oy = r[i, 1] - rl[1]
    oz = r[i, 2] - rl[2] if three else 0.0
    s = 0.0
    s += ox * ox
    s += oy * oy
    if three:
        s += oz * oz
    return ox, oy, oz, math.sqrt(s)


@kernel
def ring_spring(i, gain, data, tune, positions, leader_position):
    """:class:`LeaderRingSpring`: ``-gain unit(r_i - r_l) (|r_i - r_l| - data[0])``."""
    ox, oy, oz, dist = leader_offset(i, positions, leader_position)
    stretch = dist - data[0]
    return (-gain * (ox / dist * stretch), -gain * (oy / dist * stretch),
            -gain * (oz / dist * stretch))


@kernel
def velocity_match(i, gain, data, tune, velocities, leader_velocity):
    """:class:`LeaderVelocityMatch`: ``-gain (v_i - v_l)``."""
    v, vl = velocities, leader_velocity
    pz = -gain * (v[i, 2] - vl[2]) if v.shape[1] == 3 else 0.0
    return -gain * (v[i, 0] - vl[0]), -gain * (v[i, 1] - vl[1]), pz


@kernel
def obstacle_strengths(data, tune, scratch, obstacle_distance, obstacle_radius, power_workspace):
    """:class:`ObstaclePowerRepulsion`, once a step: ``(reach / d) ** power`` of every agent and
    obstacle into ``scratch[i * O + o]``; ``data`` = (power, surface, whole power),
    ``tune`` = (reach,)."""
    n_obs, n_agents = obstacle_distance.shape
    n = n_agents * n_obs
    if n == 0:
        return
    reach, power, surface, whole = tune[0], data[0], data[1] != 0.0, data[2] != 0.0
    for i in range(n_agents):
        for o in range(n_obs):
            dist = obstacle_distance[o, i]
            if surface:
                dist = dist - obstacle_radius[o]
            if whole:
                scratch[i * n_obs + o] = whole_power_of(reach / dist, int(power))
            else:
                scratch[i * n_obs + o] = reach / dist
    if not whole:
        array_power(power_workspace, scratch, n, power)


@kernel
def obstacle_push(i, gain, data, tune, scratch, obstacle_direction):
    """:class:`ObstaclePowerRepulsion`: ``gain sum_o dir_o w_o`` (``w`` from the step's
    :func:`obstacle_strengths`)."""
    n_obs, _, dim = obstacle_direction.shape
    px = py = pz = 0.0
    for o in range(n_obs):
        w = scratch[i * n_obs + o]
        px += obstacle_direction[o, i, 0] * w
        py += obstacle_direction[o, i, 1] * w
        if dim == 3:
            pz += obstacle_direction[o, i, 2] * w
    return gain * px, gain * py, gain * pz


@kernel
def offset_spring(i, gain, data, tune, positions, leader_position, leader_velocity):
    """:class:`LeaderOffsetSpring`: ``-gain ((r_i - r_l) - slot_i)``, the slot turned to the
    leader's heading when ``data[0]`` is 1; ``data[1:]`` the slots (A, D) row by row."""
    r, rl, vl = positions, leader_position, leader_velocity
    dim = r.shape[1]
    three = dim == 3
    base = 1 + i * dim
    sx, sy = data[base], data[base + 1]
    sz = data[base + 2] if three else 0.0
    if data[0] != 0.0:
        s = 0.0
        s += vl[0] * vl[0]
        s += vl[1] * vl[1]
        speed = math.sqrt(s)
        if speed > 0.0:
            cos = vl[0] / speed
            sin = vl[1] / speed
        else:
            cos = 1.0
            sin = 0.0
        sx, sy = cos * sx - sin * sy, sin * sx + cos * sy
    pz = -gain * ((r[i, 2] - rl[2]) - sz) if three else 0.0
    return -gain * ((r[i, 0] - rl[0]) - sx), -gain * ((r[i, 1] - rl[1]) - sy), pz
