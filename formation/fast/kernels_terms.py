"""Kernels of the controller: every built-in term's contribution, their sum, the limit.

:func:`_control` is what the numpy path's control phase does for one
candidate: each term's acceleration of agent ``i`` with its gain of the
active mode, summed in the scenario's order, then the acceleration clip.
Each term kernel returns the contribution ``(x, y, z)`` of one agent (``z``
unused in 2-D), computed in the numpy path's order of operations and kept in
local variables rather than small arrays.
"""

from __future__ import annotations

import math

import numpy as np

from .codes import (F_MAX_ACC, I_HAS_ACC, I_POW_LOOP, TERM_INVERSE_DISTANCE, TERM_OBSTACLE,
                    TERM_OFFSET_SPRING, TERM_RING_SPRING, TERM_UNIT_VECTOR,
                    TERM_VELOCITY_CONSENSUS, TERM_VELOCITY_MATCH)
from .jit import INLINE, STEP, kernel
from .npmath import _call_ufunc_loop


@kernel(INLINE)
def _repulsion(unit, g, i, r, three):
    """Inverse-distance (or unit-vector) repulsion of agent ``i`` from every other agent."""
    rx, ry = r[i, 0], r[i, 1]
    rz = r[i, 2] if three else 0.0
    px = py = pz = 0.0
    for j in range(r.shape[0]):         # j == i adds (r_i - r_i) / inf, as numpy does
        dx = rx - r[j, 0]
        dy = ry - r[j, 1]
        dz = rz - r[j, 2] if three else 0.0
        if j == i:
            d2 = np.inf
        else:
            d2 = 0.0
            d2 += dx * dx
            d2 += dy * dy
            if three:
                d2 += dz * dz
        if unit:
            d2 = math.sqrt(d2)
        px += dx / d2
        py += dy / d2
        if three:
            pz += dz / d2
    return g * px, g * py, g * pz


@kernel(INLINE)
def _consensus(g, i, v, three):
    """Velocity consensus: ``-g sum_j (v_i - v_j)``."""
    vx, vy = v[i, 0], v[i, 1]
    vz = v[i, 2] if three else 0.0
    px = py = pz = 0.0
    for j in range(v.shape[0]):
        px += vx - v[j, 0]
        py += vy - v[j, 1]
        if three:
            pz += vz - v[j, 2]
    return -g * px, -g * py, -g * pz


@kernel(INLINE)
def _ring(g, radius, i, r, rl, three):
    """Leader ring spring: ``-g unit(r_i - r_l) (|r_i - r_l| - radius)``."""
    ox = r[i, 0] - rl[0]
    oy = r[i, 1] - rl[1]
    oz = r[i, 2] - rl[2] if three else 0.0
    s = 0.0
    s += ox * ox
    s += oy * oy
    if three:
        s += oz * oz
    dist = math.sqrt(s)
    stretch = dist - radius
    return -g * (ox / dist * stretch), -g * (oy / dist * stretch), -g * (oz / dist * stretch)


@kernel(INLINE)
def _match(g, i, v, vl, three):
    """Leader velocity match: ``-g (v_i - v_l)``."""
    pz = -g * (v[i, 2] - vl[2]) if three else 0.0
    return -g * (v[i, 0] - vl[0]), -g * (v[i, 1] - vl[1]), pz


@kernel(INLINE)
def _offset(g, heading, slot, r, rl, vl, three):
    """Leader offset spring towards the agent's ``slot`` (world frame, or turned to the heading)."""
    sx, sy = slot[0], slot[1]
    sz = slot[2] if three else 0.0
    if heading:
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
    pz = -g * ((r[2] - rl[2]) - sz) if three else 0.0
    return -g * ((r[0] - rl[0]) - sx), -g * ((r[1] - rl[1]) - sy), pz


@kernel(INLINE)
def _obstacle(g, strength, odir, three):
    """Obstacle repulsion of one agent: ``g sum_o dir_o w_o``.

    ``strength`` (O,): the agent's ``w_o``; ``odir`` (O, D): its directions from the obstacles.
    """
    px = py = pz = 0.0
    for o in range(strength.shape[0]):
        w = strength[o]
        px += odir[o, 0] * w
        py += odir[o, 1] * w
        if three:
            pz += odir[o, 2] * w
    return g * px, g * py, g * pz


@kernel(INLINE)
def _strengths(reach, power, surface, od, radii, loop, strength, pow_work, pow_call):
    """``(reach / d) ** power`` for every agent and obstacle into ``strength`` (A, O).

    One call of numpy's power loop on ``pow_work`` (bit-identical to ``array
    ** power``) when ``loop`` is its address, else the C library's pow.
    """
    n_obs, n_agents = od.shape
    n = n_agents * n_obs
    for i in range(n_agents):
        for o in range(n_obs):
            dist = od[o, i] - radii[o] if surface else od[o, i]
            if loop != 0:
                pow_work[i * n_obs + o] = reach / dist
            else:
                strength[i, o] = (reach / dist) ** power
    if loop != 0:
        pow_work[n] = power
        pow_call[1] = pow_call[0] + 8 * n
        pow_call[2] = pow_call[1] + 8
        pow_call[3] = n
        _call_ufunc_loop(loop, pow_call)
        for i in range(n_agents):
            for o in range(n_obs):
                strength[i, o] = pow_work[n + 1 + i * n_obs + o]


@kernel(INLINE)
def _term(kind, g, par, slot, i, r, v, rl, vl, odir, strength, three):
    """Contribution of one term (``kind``, statics ``par``) to agent ``i``."""
    if kind == TERM_INVERSE_DISTANCE or kind == TERM_UNIT_VECTOR:
        return _repulsion(kind == TERM_UNIT_VECTOR, g, i, r, three)
    if kind == TERM_VELOCITY_CONSENSUS:
        return _consensus(g, i, v, three)
    if kind == TERM_RING_SPRING:
        return _ring(g, par[0], i, r, rl, three)
    if kind == TERM_VELOCITY_MATCH:
        return _match(g, i, v, vl, three)
    if kind == TERM_OFFSET_SPRING:
        return _offset(g, par[0] != 0.0, slot, r[i], rl, vl, three)
    return _obstacle(g, strength[i], odir[:, i], three)     # TERM_OBSTACLE


@kernel(STEP)
def _clip(ax, ay, az, limit, three):
    """The acceleration clip in 2-norm, direction kept; returns (ax, ay, az, clipped)."""
    s = 0.0
    s += ax * ax
    s += ay * ay
    if three:
        s += az * az
    norm = math.sqrt(s)
    if norm > limit:
        return ax / norm * limit, ay / norm * limit, az / norm * limit, True
    return ax, ay, az, False


@kernel(INLINE)
def _control(b, mode, r, v, rl, vl, od, odir, radii, term_kind, term_par, term_vec, gains, tune,
             ipar, fpar, acc, sat, strength, pow_work, pow_call):
    """Sum the terms with the gains of ``mode`` and limit: fills ``acc`` (A, D) and ``sat`` (A,)."""
    n_agents, dim = r.shape
    three = dim == 3
    n_terms = term_kind.shape[0]
    for k in range(n_terms):
        if term_kind[k] == TERM_OBSTACLE and od.shape[0] > 0:
            _strengths(tune[b, k], term_par[k, 0], term_par[k, 1] != 0.0, od, radii,
                       ipar[I_POW_LOOP], strength[k], pow_work, pow_call)
    limited = ipar[I_HAS_ACC] == 1
    for i in range(n_agents):
        ax = ay = az = 0.0
        for k in range(n_terms):
            px, py, pz = _term(term_kind[k], gains[b, k, mode], term_par[k], term_vec[k, i], i, r,
                               v, rl, vl, odir, strength[k], three)
            if k == 0:
                ax, ay, az = px, py, pz
            else:
                ax = ax + px
                ay = ay + py
                az = az + pz
        clipped = False
        if limited:
            ax, ay, az, clipped = _clip(ax, ay, az, fpar[F_MAX_ACC], three)
        acc[i, 0] = ax
        acc[i, 1] = ay
        if three:
            acc[i, 2] = az
        sat[i] = clipped
