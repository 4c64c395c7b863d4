"""Kernels of the built-in obstacles (:mod:`formation.plugins.obstacles`), on the contract of
:mod:`formation.kernels`."""

from __future__ import annotations

import math

from formation.kernels import kernel


@kernel
def circle_measure(data, tune, t, x, y, z):
    """:class:`Circle` (a vertical cylinder in 3-D), ``data`` = (cx, cy, radius): the distance
    from the axis and the unit direction away from it (``dz`` 0)."""
    ox = x - data[0]
    oy = y - data[1]
    s = 0.0
    s += ox * ox
    s += oy * oy
    dist = math.sqrt(s)
    if dist > 0.0:
        return dist, ox / dist, oy / dist, 0.0
    return dist, 0.0, 0.0, 0.0


@kernel
def circle_radius(data, tune):
    return data[2]
