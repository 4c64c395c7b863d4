"""Kernels of the step context: the leader's state, obstacle measurements, the schedule.

What :class:`formation.interfaces.StepContext` holds of the leader and the
obstacles, and the closest agent pair, computed as the numpy path computes
them; and the gain schedule's mode from that context.
"""

from __future__ import annotations

import math

import numpy as np

from .codes import (F_LEADER_SPEED, I_LEADER, I_LEADER_STOP, LEADER_CONSTANT,
                    SCHED_HYSTERESIS, SCHED_LATCHED)
from .jit import INLINE, STEP, kernel
from .npmath import _nan_min


@kernel(INLINE)
def _leader_state(t, ipar, fpar, points, units, arrive, rl, vl):
    dim = rl.shape[0]
    if ipar[I_LEADER] == LEADER_CONSTANT:
        for d in range(dim):
            rl[d] = points[0, d] + points[1, d] * t
            vl[d] = points[1, d]
        return
    n_points = arrive.shape[0]
    count = 0                                 # np.searchsorted(arrive, t, side="right")
    while count < n_points and arrive[count] <= t:
        count += 1
    leg = min(count - 1, units.shape[0] - 1)
    leg = max(leg, 0)
    if t >= arrive[n_points - 1] and ipar[I_LEADER_STOP] == 1:
        for d in range(dim):
            rl[d] = points[n_points - 1, d]
            vl[d] = 0.0
    else:
        speed = fpar[F_LEADER_SPEED]
        elapsed = t - arrive[leg]
        for d in range(dim):
            vl[d] = units[leg, d] * speed
            rl[d] = points[leg, d] + vl[d] * elapsed


@kernel(INLINE)
def _context(t, r, rl, vl, ipar, fpar, points, units, arrive, centers, radii, od, odir, passed):
    """The leader and obstacle part of a StepContext; returns its scalars.

    Fills ``rl``, ``vl``, ``od`` (O, A), ``odir`` (O, A, D) and updates the
    per-obstacle ``passed`` latch. Returns (leader-obstacle distance, leader
    passed every obstacle, closest agent pair distance, smallest clearance).
    """
    n_agents, dim = r.shape
    n_obs = centers.shape[0]
    _leader_state(t, ipar, fpar, points, units, arrive, rl, vl)
    leader_distance = np.inf
    all_passed = True
    clearance = np.inf
    for o in range(n_obs):
        cx, cy = centers[o, 0], centers[o, 1]
        for i in range(n_agents):
            ox = r[i, 0] - cx
            oy = r[i, 1] - cy
            s = 0.0
            s += ox * ox
            s += oy * oy
            dist = math.sqrt(s)
            od[o, i] = dist
            if dist > 0.0:
                odir[o, i, 0] = ox / dist
                odir[o, i, 1] = oy / dist
            else:
                odir[o, i, 0] = 0.0
                odir[o, i, 1] = 0.0
            for d in range(2, dim):
                odir[o, i, d] = 0.0
            clearance = _nan_min(clearance, dist - radii[o])
        ox = rl[0] - cx
        oy = rl[1] - cy
        s = 0.0
        s += ox * ox
        s += oy * oy
        dist = math.sqrt(s)
        leader_distance = _nan_min(leader_distance, dist)
        if not passed[o]:
            if dist > 0.0:
                dx = ox / dist
                dy = oy / dist
            else:
                dx = 0.0
                dy = 0.0
            dot = 0.0
            dot += dx * vl[0]
            dot += dy * vl[1]
            for d in range(2, dim):
                dot += 0.0 * vl[d]
            passed[o] = dot > 0.0
        all_passed = all_passed and passed[o]
    smallest = np.inf      # sqrt is monotonic: the root of the least square is the least distance
    for i in range(n_agents):
        for j in range(i + 1, n_agents):
            s = 0.0
            for d in range(dim):
                x = r[i, d] - r[j, d]
                s += x * x
            smallest = _nan_min(smallest, s)
    return leader_distance, all_passed, math.sqrt(smallest), clearance


@kernel(STEP)
def _schedule(sched, avoiding, leader_distance, switch, leader_passed, hysteresis):
    """Whether the avoidance gains are on after this step (latched or with hysteresis)."""
    if sched == SCHED_LATCHED:
        return avoiding or leader_distance < switch
    if sched == SCHED_HYSTERESIS:
        near = leader_distance < switch
        clear = leader_passed and leader_distance > switch + hysteresis
        return (avoiding or near) and not clear
    return avoiding
