"""Obstacle geometries."""

from __future__ import annotations

from typing import ClassVar

import numpy as np

from formation.interfaces import Obstacle
from formation.kernels import ObstacleKernels, Packed
from formation.params import REQUIRED, Param


class Circle(Obstacle):
    """A circle in 2-D; in 3-D a vertical cylinder (infinite along z).

    Parameters
    ----------
    center : list of float, m
        Centre (x, y); a third component, if given, is ignored by the geometry.
    radius : float, m
        Radius of the surface.
    """

    params = (
        Param("center", "m", "centre (x, y)", REQUIRED, kind="vector"),
        Param("radius", "m", "radius of the surface", REQUIRED, lower=0.0),
    )
    #: sample parameters for formation.testing (a 2-D circle, and a 3-D cylinder)
    conformance_params: ClassVar = [
        {"center": [0.0, 0.0], "radius": 20.0},
        {"center": [3.0, -2.0, 1.0], "radius": 1.5},
    ]

    kernels = ObstacleKernels(measure="formation.plugins.obstacles_kernels:circle_measure",
                              radius="formation.plugins.obstacles_kernels:circle_radius")

    def kernel_pack(self, layout):
        """(centre x, centre y, radius)."""
        return Packed([self._center[0], self._center[1], float(self.radius)])

    def validate(self):
        if len(self.center) not in (2, 3):
            raise ValueError("center: expected 2 or 3 components")
        self._center = np.asarray(self.center[:2], dtype=np.float64)

    def measure(self, positions):
        offset = positions[..., :2] - self._center
        distance = np.sqrt(np.sum(offset**2, axis=-1))
        # a point exactly at the centre (the paper's leader at t = 10 s) has no direction
        direction = np.divide(offset, distance[..., None], out=np.zeros_like(offset),
                              where=distance[..., None] > 0.0)
        if positions.shape[-1] > 2:
            pad = np.zeros(positions.shape[:-1] + (positions.shape[-1] - 2,))
            direction = np.concatenate([direction, pad], axis=-1)
        return distance, direction
