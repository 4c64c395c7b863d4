"""Virtual-leader trajectories."""

from __future__ import annotations

from typing import ClassVar

import numpy as np

from formation.interfaces import Leader
from formation.kernels import LeaderKernels, NoKernel, Packed
from formation.params import REQUIRED, Param


class ConstantVelocityLeader(Leader):
    """Straight line ``r(t) = start + velocity * t``.

    Parameters
    ----------
    start : list of float, m
        Position at t = 0.
    velocity : list of float, m/s
        Constant velocity.
    """

    params = (
        Param("start", "m", "position at t = 0", REQUIRED, kind="vector"),
        Param("velocity", "m/s", "constant velocity", REQUIRED, kind="vector"),
    )
    #: sample parameters for formation.testing (2-D as published, and 3-D)
    conformance_params: ClassVar = [
        {"start": [-50.0, -50.0], "velocity": [5.0, 5.0]},
        {"start": [0.0, 10.0, 5.0], "velocity": [1.0, -2.0, 0.5]},
    ]

    kernels = LeaderKernels(state="formation.plugins.leaders_kernels:constant_velocity")

    def kernel_pack(self, layout):
        """(start, velocity)."""
        return Packed([*np.asarray(self.start, dtype=np.float64),
                       *np.asarray(self.velocity, dtype=np.float64)])

    def validate(self):
        if len(self.start) != len(self.velocity):
            raise ValueError("velocity: expected as many components as start")
        self._start = np.asarray(self.start)
        self._velocity = np.asarray(self.velocity)

    @property
    def dim(self) -> int:
        return len(self.start)

    def state(self, t, batch):
        position = self._start + self._velocity * t
        return (np.broadcast_to(position, (batch, self.dim)),
                np.broadcast_to(self._velocity, (batch, self.dim)))


class WaypointLeader(Leader):
    """Piecewise-straight path through waypoints at constant speed.

    Parameters
    ----------
    waypoints : list of list of float, m
        At least two points; the leader starts at the first.
    speed : float, m/s
        Speed along the path.
    after_end : {"continue", "stop"}
        Past the last waypoint, keep flying along the last leg or hover there.
    """

    params = (
        Param("waypoints", "m", "points of the path, the first is the start", REQUIRED,
              kind="vectors"),
        Param("speed", "m/s", "speed along the path", REQUIRED, lower=0.0, lower_open=True),
        Param("after_end", "-", "past the last waypoint: continue along the last leg or stop",
              "continue", kind="str", choices=("continue", "stop")),
    )
    #: sample parameters for formation.testing
    conformance_params: ClassVar = [
        {"waypoints": [[0.0, 0.0], [30.0, 0.0], [30.0, 40.0]], "speed": 2.5},
        {"waypoints": [[0.0, 0.0, 0.0], [10.0, 10.0, 5.0]], "speed": 1.0, "after_end": "stop"},
    ]

    kernels = LeaderKernels(state="formation.plugins.leaders_kernels:waypoints")

    def kernel_pack(self, layout):
        """(points N, speed, stop at the end, points (N, D), units (N - 1, D), arrival times (N,))."""
        if self.after_end not in ("continue", "stop"):
            raise NoKernel(f"after_end={self.after_end!r}")
        return Packed([len(self._points), float(self.speed), float(self.after_end == "stop"),
                       *self._points.reshape(-1), *self._units.reshape(-1), *self._arrive])

    def validate(self):
        points = self.waypoints
        if len(points) < 2:
            raise ValueError("waypoints: expected at least two points")
        if len({len(p) for p in points}) != 1:
            raise ValueError("waypoints: expected every point to have the same dimension")
        self._points = np.asarray(points, dtype=np.float64)
        legs = np.diff(self._points, axis=0)
        lengths = np.linalg.norm(legs, axis=1)
        if np.any(lengths == 0.0):
            raise ValueError("waypoints: expected consecutive points to differ")
        self._units = legs / lengths[:, None]
        self._arrive = np.concatenate([[0.0], np.cumsum(lengths)]) / self.speed

    @property
    def dim(self) -> int:
        return self._points.shape[1]

    def state(self, t, batch):
        last = len(self._units) - 1
        leg = min(int(np.searchsorted(self._arrive, t, side="right")) - 1, last)
        leg = max(leg, 0)
        if t >= self._arrive[-1] and self.after_end == "stop":
            position, velocity = self._points[-1], np.zeros(self.dim)
        else:
            velocity = self._units[leg] * self.speed
            position = self._points[leg] + velocity * (t - self._arrive[leg])
        return (np.broadcast_to(position, (batch, self.dim)),
                np.broadcast_to(velocity, (batch, self.dim)))
