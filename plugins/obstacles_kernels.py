"""Kernels of the built-in obstacles (:mod:`formation.plugins.obstacles`), on the contract of
:mod:`formation.kernels`."""

from __future__ import annotations

import math

from formation.kernels import kernel


@kernel
def _axis(x, y, cx, cy):
    """Distance of ``(x, y)`` from a vertical axis at ``(cx, cy)`` and the unit direction away
    from it (``dz`` 0; no direction on the axis), in :func:`circle_measure`'s operations."""
    ox = x - cx
    oy = y - cy
    s = 0.0
    s += ox * ox
    s += oy * oy
    dist = math.sqrt(s)
    if dist > 0.0:
        return dist, ox / dist, oy / dist, 0.0
    return dist, 0.0, 0.0, 0.0


@kernel
def circle_measure(data, tune, t, x, y, z):
    """:class:`Circle` (a vertical cylinder in 3-D), ``data`` = (cx, cy)."""
    return _axis(x, y, data[0], data[1])


@kernel
def tuned_radius(data, tune):
    """The candidate's radius, the circles' one tunable."""
    return tune[0]


@kernel
def moving_measure(data, tune, t, x, y, z):
    """:class:`MovingCircle`, ``data`` = (start x, start y, velocity x, velocity y): the centre
    at ``t`` is ``start + velocity * t``."""
    return _axis(x, y, data[0] + data[2] * t, data[1] + data[3] * t)


@kernel
def moving_passed(data, tune, t, x, y, z, vx, vy, vz):
    """:meth:`MovingCircle.passed`: the direction from the centre . the velocity relative to
    it > 0."""
    dist, dx, dy, dz = moving_measure(data, tune, t, x, y, z)
    dot = 0.0
    dot += dx * (vx - data[2])
    dot += dy * (vy - data[3])
    return dot > 0.0
