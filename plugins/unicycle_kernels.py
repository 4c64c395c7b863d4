"""Kernels of :class:`formation.plugins.unicycle.Unicycle` (fixed-wing kinematics), on the
contract of :mod:`formation.kernels`.

``data``: dt, dt/2 and dt^2/2, computed by :meth:`Unicycle.kernel_pack` as its numpy
method computes them; ``tune``: the candidate's ``min_speed``, ``max_speed``,
``max_turn_rate``, ``max_acceleration`` and ``max_climb_rate`` (declaration order); no
state. Every agent follows :meth:`Unicycle.step`'s arithmetic operation for operation
(the half turn's series, or :func:`math.sin` and :func:`math.cos`, there as here), so the
two agree bit for bit.
"""

from __future__ import annotations

import math

from formation.kernels import kernel
from formation.plugins.unicycle import COS_SERIES, SERIES_LIMIT, SINC_SERIES

DT, HALF_DT, DT2_HALF = range(3)
MIN_SPEED, MAX_SPEED, MAX_TURN, MAX_ACCEL, MAX_CLIMB = range(5)
#: below min_speed times this an agent has no heading of its own (formation.plugins.unicycle)
STALLED = 1.0 - 1e-6


@kernel
def clip(x, low, high):
    """``np.clip(x, low, high)`` as ``np.minimum(np.maximum(x, low), high)``."""
    return min(max(x, low), high)


@kernel
def clipped_ramp(start, rate, dt, dt2_half, low, high):
    """Distance and end value of ``x' = rate`` from ``start`` over ``dt``, ``x`` held in
    ``[low, high]`` once it reaches a bound (the exact integral; see
    :func:`formation.plugins.unicycle.clipped_ramp`)."""
    raw = start + rate * dt
    if raw > high:
        t = (high - start) / rate
        return start * t + rate * (t * t * 0.5) + high * (dt - t), high
    if raw < low:
        t = (low - start) / rate
        return start * t + rate * (t * t * 0.5) + low * (dt - t), low
    return start * dt + rate * dt2_half, raw


@kernel
def series(c, x):
    """``c[0] + c[1] x + ... + c[5] x^5`` by Estrin's scheme, as
    :func:`formation.plugins.unicycle.series` sums it."""
    x2 = x * x
    return (c[0] + c[1] * x) + x2 * ((c[2] + c[3] * x) + x2 * (c[4] + c[5] * x))


@kernel
def unicycle(data, tune, state, dt, r, v, a, r_next, v_next):
    """Every agent's next position and velocity with the command ``a`` held over ``dt``."""
    n_agents, dim = r.shape
    low, high = tune[MIN_SPEED], tune[MAX_SPEED]
    turn, accel = tune[MAX_TURN], tune[MAX_ACCEL]
    dt2_half = data[DT2_HALF]
    for i in range(n_agents):
        wx, wy, ux, uy = v[i, 0], v[i, 1], a[i, 0], a[i, 1]
        norm = math.sqrt(wx * wx + wy * wy)
        s0 = clip(norm, low, high)
        if norm < low * STALLED:            # too slow to have a heading: the command's, or +x
            wx, wy = ux, uy
            norm = math.sqrt(ux * ux + uy * uy)
            s0 = low
            if not norm > 0.0:
                wx, wy, norm = 1.0, 0.0, 1.0
        inverse = 1.0 / norm
        per_speed = inverse if s0 == norm else 1.0 / s0
        along = clip((ux * wx + uy * wy) * inverse, -accel, accel)
        rate = clip((uy * wx - ux * wy) * inverse * per_speed, -turn, turn)
        tx, ty = wx * inverse, wy * inverse
        length, s1 = clipped_ramp(s0, along, dt, dt2_half, low, high)
        half = rate * data[HALF_DT]
        if abs(half) <= SERIES_LIMIT:
            x = half * half
            sinc, cs = series(SINC_SERIES, x), series(COS_SERIES, x)
        else:
            sinc = math.sin(half) / half
            cs = math.cos(half)
        sn = half * sinc
        chord = length * sinc
        mx = cs * tx - sn * ty
        my = sn * tx + cs * ty
        r_next[i, 0] = r[i, 0] + chord * mx
        r_next[i, 1] = r[i, 1] + chord * my
        v_next[i, 0] = s1 * (cs * mx - sn * my)
        v_next[i, 1] = s1 * (sn * mx + cs * my)
        if dim == 3:
            climb = tune[MAX_CLIMB]
            vz = clip(v[i, 2], -climb, climb)
            rise, vz1 = clipped_ramp(vz, a[i, 2], dt, dt2_half, -climb, climb)
            r_next[i, 2] = r[i, 2] + rise
            v_next[i, 2] = vz1
