"""Gain schedules: which gain set (mode) is active for each candidate."""

from __future__ import annotations

import numpy as np

from formation.interfaces import GainSchedule
from formation.kernels import Packed, ScheduleKernels
from formation.params import Param


class ConstantSchedule(GainSchedule):
    """One gain set for the whole run (mode ``cruise``)."""

    modes = ("cruise",)

    kernels = ScheduleKernels(select="formation.plugins.schedules_kernels:constant")

    def select(self, ctx, params, state):
        return np.zeros(ctx.batch, dtype=np.int64)


class LatchedDistanceSwitch(GainSchedule):
    """The paper's "sliding mode": avoidance gains once the leader comes near.

    Switches from ``cruise`` to ``avoidance`` the first time the leader's
    distance to the nearest obstacle core is below ``switch_distance``, and
    stays in ``avoidance`` for the rest of the run.

    Parameters
    ----------
    switch_distance : float, m
        The paper's ``d_react`` (design variable ``x6``).
    """

    modes = ("cruise", "avoidance")
    params = (
        Param("switch_distance", "m", "leader-obstacle distance that switches to avoidance (d_react)",
              50.0, lower=0.0, role="tunable"),
    )

    kernels = ScheduleKernels(select="formation.plugins.schedules_kernels:latched", reads=("state", "leader_obstacle_distance"))

    def kernel_pack(self, layout):
        return Packed(state=1)

    def init_state(self, batch):
        return {"latched": np.zeros(batch, dtype=bool)}

    def select(self, ctx, params, state):
        state["latched"] |= ctx.leader_obstacle_distance < params["switch_distance"]
        return state["latched"].astype(np.int64)


class HysteresisDistanceSwitch(GainSchedule):
    """Avoidance near an obstacle, back to cruise once it is passed and left behind.

    Switches to ``avoidance`` when the leader's distance to the nearest
    obstacle core drops below ``switch_distance``; returns to ``cruise`` when
    the leader has passed every obstacle and is farther than
    ``switch_distance + hysteresis`` from the nearest.

    Parameters
    ----------
    switch_distance : float, m
        Distance that switches to avoidance.
    hysteresis : float, m
        Extra distance before returning to cruise (prevents chattering).
    """

    modes = ("cruise", "avoidance")
    params = (
        Param("switch_distance", "m", "leader-obstacle distance that switches to avoidance",
              50.0, lower=0.0, role="tunable"),
        Param("hysteresis", "m", "extra distance before returning to cruise", 10.0, lower=0.0),
    )

    kernels = ScheduleKernels(select="formation.plugins.schedules_kernels:hysteresis",
                              reads=("state", "leader_obstacle_distance", "leader_passed"))

    def kernel_pack(self, layout):
        """(hysteresis); the latch in ``state``."""
        return Packed([self.hysteresis], state=1)

    def init_state(self, batch):
        return {"avoiding": np.zeros(batch, dtype=bool)}

    def select(self, ctx, params, state):
        distance = ctx.leader_obstacle_distance
        near = distance < params["switch_distance"]
        clear = ctx.leader_passed & (distance > params["switch_distance"] + self.hysteresis)
        state["avoiding"] = (state["avoiding"] | near) & ~clear
        return state["avoiding"].astype(np.int64)
