"""Sizes and groups the conformance kit checks with (see :mod:`formation.testing`)."""

from __future__ import annotations

from formation.interfaces import (ControllerTerm, Dynamics, FailureCheck, GainSchedule, Leader, Limits,
                          Metric, Obstacle)
from formation.kernels import (CheckKernels, DynamicsKernels, LeaderKernels, LimitsKernels, MetricKernels,
                       ObstacleKernels, ScheduleKernels, TermKernels)

#: interface of each registry group the kit checks as a component (optimisers: see OPTIMISERS)
INTERFACES: dict[str, type] = {
    "dynamics": Dynamics,
    "terms": ControllerTerm,
    "schedules": GainSchedule,
    "leaders": Leader,
    "obstacles": Obstacle,
    "limits": Limits,
    "checks": FailureCheck,
    "metrics": Metric,
}
#: the optimiser group, checked on a small optimisation problem instead of contexts
OPTIMISERS = "optimisers"

BATCH = 3
"""Candidates in every batched call (B)."""
AGENTS = 4
"""Agents in every context (A)."""
DIMS = (2, 3)
"""Spatial dimensions checked (D)."""
OBSTACLE_COUNTS = (0, 1, 2)
"""Obstacles in the contexts of context-based groups (O)."""
DT = 0.1
"""Step of synthetic runs, s."""
RUN_STEPS = 120
"""Steps of a synthetic run (:func:`formation.testing.make_run`)."""

#: fields of StepContext passed to its constructor, in order
CTX_FIELDS = ("step", "t", "positions", "velocities", "leader_position", "leader_velocity",
              "obstacle_distance", "obstacle_direction", "obstacle_radius",
              "leader_obstacle_distance", "leader_passed")
#: fields the engine sets after construction (mode; then the limited command)
CTX_LATE = ("mode", "acceleration", "saturated")
#: pairwise quantities computed on first use and shared by every reader
CTX_CACHED = ("relative_positions", "squared_distances", "distances", "clearance",
              "leader_offset", "leader_distance")
#: groups whose methods take a StepContext
CONTEXT_GROUPS = ("terms", "checks", "schedules", "metrics")
#: group -> the kernel description its interface uses (metrics: SettlingKernels for a
#: settling metric)
KERNEL_GROUPS = {"terms": TermKernels, "dynamics": DynamicsKernels, "schedules": ScheduleKernels,
                 "leaders": LeaderKernels, "obstacles": ObstacleKernels, "limits": LimitsKernels,
                 "checks": CheckKernels, "metrics": MetricKernels}
