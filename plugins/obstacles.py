"""Obstacle geometries: a fixed circle and a circle moving at constant velocity."""

from __future__ import annotations

from typing import ClassVar

import numpy as np

from formation.interfaces import Obstacle
from formation.kernels import ObstacleKernels, Packed
from formation.kernels.shapes import circle_measure
from formation.params import REQUIRED, Param

_K = "formation.plugins.obstacles_kernels:"
RADIUS = Param("radius", "m", "radius of the surface", REQUIRED, lower=0.0, role="tunable")
"""The circles' radius: tunable, so that a design (or a study of obstacle size) may set it
per candidate (``sets: obstacles[I].radius``)."""



class Circle(Obstacle):
    """A circle in 2-D; in 3-D a vertical cylinder (infinite along z).

    Parameters
    ----------
    center : list of float, m
        Centre (x, y); a third component, if given, is ignored by the geometry.
    radius : float, m
        Radius of the surface (tunable).
    """

    params = (
        Param("center", "m", "centre (x, y)", REQUIRED, kind="vector"),
        RADIUS,
    )
    #: sample parameters for formation.testing (a 2-D circle, and a 3-D cylinder)
    conformance_params: ClassVar = [
        {"center": [0.0, 0.0], "radius": 20.0},
        {"center": [3.0, -2.0, 1.0], "radius": 1.5},
    ]

    kernels = ObstacleKernels(measure=_K + "circle_measure", radius=_K + "tuned_radius")

    def kernel_pack(self, layout):
        """(centre x, centre y); the radius is the candidate's ``tune[0]``."""
        return Packed([self._center[0], self._center[1]])

    def validate(self):
        if len(self.center) not in (2, 3):
            raise ValueError("center: expected 2 or 3 components")
        self._center = np.asarray(self.center[:2], dtype=np.float64)

    def measure(self, positions, t, params):
        return circle_measure(positions, self._center)

    def radius_of(self, params, batch):
        return np.asarray(params["radius"], dtype=np.float64)


class MovingCircle(Obstacle):
    """A circle (a vertical cylinder in 3-D) whose centre moves at constant velocity.

    The centre at time ``t`` is ``start + velocity * t``. The leader has
    passed it once its distance from the centre grows: the direction from
    the centre to the leader is less than 90 degrees from the leader's
    velocity *relative to the centre* (for an obstacle at rest, the rule of
    a fixed one). An obstacle that overtakes the leader from behind is
    passed only once it is ahead; one crossing the leader's path, at the
    closest approach.

    Parameters
    ----------
    start : list of float, m
        Centre at ``t = 0``, ``agents.dim`` components (z is ignored by the geometry).
    velocity : list of float, m/s
        Velocity of the centre, ``agents.dim`` components (z ignored).
    radius : float, m
        Radius of the surface (tunable).
    """

    params = (
        Param("start", "m", "centre at t = 0", REQUIRED, kind="vector"),
        Param("velocity", "m/s", "velocity of the centre", REQUIRED, kind="vector"),
        RADIUS,
    )
    moves: ClassVar = True
    #: sample parameters for formation.testing (2-D, and 3-D)
    conformance_params: ClassVar = [
        {"start": [10.0, -5.0], "velocity": [-1.0, 0.5], "radius": 6.0},
        {"start": [0.0, 30.0, 2.0], "velocity": [0.3, -2.0, 0.0], "radius": 2.0},
    ]

    kernels = ObstacleKernels(measure=_K + "moving_measure", radius=_K + "tuned_radius",
                              passed=_K + "moving_passed")

    def kernel_pack(self, layout):
        """(start x, start y, velocity x, velocity y); the radius is the candidate's ``tune[0]``."""
        return Packed([*self._start, *self._velocity])

    def validate(self):
        for name in ("start", "velocity"):
            if len(getattr(self, name)) not in (2, 3):
                raise ValueError(f"{name}: expected 2 or 3 components")
        if len(self.start) != len(self.velocity):
            raise ValueError(f"velocity: expected {len(self.start)} components, as start, got "
                             f"{len(self.velocity)}")
        self._start = np.asarray(self.start[:2], dtype=np.float64)
        self._velocity = np.asarray(self.velocity[:2], dtype=np.float64)

    def check_dimensions(self, agents, dim):
        if len(self.start) != dim:
            raise ValueError(f"start: expected {dim} components (agents.dim), got {len(self.start)}")

    def center_at(self, t: float) -> np.ndarray:
        """The centre's x-y position at ``t`` (s), shape (2,)."""
        return self._start + self._velocity * t

    def measure(self, positions, t, params):
        return circle_measure(positions, self.center_at(t))

    def radius_of(self, params, batch):
        return np.asarray(params["radius"], dtype=np.float64)

    def passed(self, position, velocity, t, params):
        _, direction = self.measure(position[:, None, :], t, params)
        relative = velocity[:, :2] - self._velocity
        return np.sum(direction[:, 0, :2] * relative, axis=-1) > 0.0
