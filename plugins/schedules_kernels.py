"""Kernels of the built-in gain schedules (:mod:`formation.plugins.schedules`), on the contract
of :mod:`formation.kernels`. The latch (avoidance on) is ``state[0]``."""

from __future__ import annotations

from formation.kernels import kernel


@kernel
def constant(data, tune):
    """:class:`ConstantSchedule`: always the first mode."""
    return 0


@kernel
def latched(data, tune, state, leader_obstacle_distance):
    """:class:`LatchedDistanceSwitch`: avoidance from the first step the leader is within
    ``tune[0]`` (the switch distance) of an obstacle, for good."""
    on = state[0] != 0.0 or leader_obstacle_distance < tune[0]
    state[0] = 1.0 if on else 0.0
    return 1 if on else 0


@kernel
def hysteresis(data, tune, state, leader_obstacle_distance, leader_passed):
    """:class:`HysteresisDistanceSwitch`: avoidance within ``tune[0]``, back to cruise once the
    leader has passed and is ``data[0]`` (the hysteresis) beyond it."""
    switch = tune[0]
    near = leader_obstacle_distance < switch
    clear = leader_passed and leader_obstacle_distance > switch + data[0]
    on = (state[0] != 0.0 or near) and not clear
    state[0] = 1.0 if on else 0.0
    return 1 if on else 0
