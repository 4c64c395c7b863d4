"""What a component reads about one time step of a batch (:mod:`formation.interfaces`)."""

from __future__ import annotations

from functools import cached_property

import numpy as np


class StepContext:
    """Everything a component may read about one time step of a batch.

    Attributes
    ----------
    step : int
        Step index ``k``; ``t = k * dt``.
    t : float
        Time in s.
    positions, velocities : ndarray, shape (B, A, D)
        Agents' state in m and m/s.
    leader_position, leader_velocity : ndarray, shape (B, D)
        Virtual leader's state.
    obstacle_distance : ndarray, shape (B, O, A)
        Distance of each agent from each obstacle's core (centre for circles) in m.
    obstacle_direction : ndarray, shape (B, O, A, D)
        Unit vector from the obstacle's core towards each agent.
    obstacle_radius : ndarray, shape (B, O)
        Each candidate's distance from core to surface (a design may set it);
        clearance is ``distance - radius``. The constructor also takes ``(O,)``,
        one radius for every candidate.
    leader_obstacle_distance : ndarray, shape (B,)
        Leader's distance to the nearest obstacle core (``inf`` with none).
    leader_passed : ndarray of bool, shape (B,)
        The leader has passed every obstacle (latched per obstacle).
    mode : ndarray of int, shape (B,)
        Index of the active gain mode (set once the schedule has chosen).
    acceleration : ndarray, shape (B, A, D)
        Commanded, limited acceleration held over the step from ``t`` to ``t + dt``.
    saturated : ndarray of bool, shape (B, A)
        Whether the acceleration limit clipped each agent's command.
    filter_active : ndarray of bool, shape (B, A), or None
        The safety filter (``controller.filter``) changed the agent's command
        this step. ``None`` (as the three below) when the scenario has no filter.
    filter_change : ndarray, shape (B, A), or None
        How far the filter moved the command the agent gets, m/s^2: the norm
        of the limited filtered command minus the limited nominal one (the
        terms' sum); 0 where the filter left it alone.
    filter_infeasibility : ndarray, shape (B, A), or None
        How far from feasible the agent's filter problem was, m/s^2: the
        largest violation of a barrier constraint by the filtered command
        (0 when every constraint held).
    barrier : ndarray, shape (B,), or None
        The lowest barrier value over agents and barriers this step (m for
        the built-in ``cbf``; below 0: inside a safety margin). ``nan`` on a
        step whose command the filter did not compute (step 0 of the paper order).

    Pairwise quantities are computed on first use and shared by every term
    and check that reads them.
    """

    #: attributes that are not per-candidate (everything else has leading dimension B)
    shared = ("step", "t")

    def __init__(self, step, t, positions, velocities, leader_position, leader_velocity,
                 obstacle_distance, obstacle_direction, obstacle_radius, leader_obstacle_distance,
                 leader_passed):
        self.step = step
        self.t = t
        self.positions = positions
        self.velocities = velocities
        self.leader_position = leader_position
        self.leader_velocity = leader_velocity
        self.obstacle_distance = obstacle_distance
        self.obstacle_direction = obstacle_direction
        radius = np.asarray(obstacle_radius, dtype=np.float64)
        if radius.ndim == 1:            # one radius per obstacle, the same for every candidate
            radius = np.broadcast_to(radius, (positions.shape[0], radius.shape[0]))
        self.obstacle_radius = radius
        self.leader_obstacle_distance = leader_obstacle_distance
        self.leader_passed = leader_passed
        self.mode = None
        self.acceleration = None
        self.saturated = None
        self.filter_active = None
        self.filter_change = None
        self.filter_infeasibility = None
        self.barrier = None

    @property
    def batch(self) -> int:
        return self.positions.shape[0]

    @cached_property
    def relative_positions(self) -> np.ndarray:
        """``r_i - r_j``, shape (B, A, A, D)."""
        r = self.positions
        return r[:, :, None, :] - r[:, None, :, :]

    @cached_property
    def squared_distances(self) -> np.ndarray:
        """``|r_i - r_j|^2``, shape (B, A, A); the diagonal is ``inf``."""
        d2 = np.sum(self.relative_positions**2, axis=-1)
        idx = np.arange(d2.shape[1])
        d2[:, idx, idx] = np.inf
        return d2

    @cached_property
    def distances(self) -> np.ndarray:
        """``|r_i - r_j|``, shape (B, A, A); the diagonal is ``inf``."""
        return np.sqrt(self.squared_distances)

    @cached_property
    def clearance(self) -> np.ndarray:
        """Distance from each agent to each obstacle surface, shape (B, O, A)."""
        return self.obstacle_distance - self.obstacle_radius[:, :, None]

    @cached_property
    def leader_offset(self) -> np.ndarray:
        """``r_i - r_vl``, shape (B, A, D)."""
        return self.positions - self.leader_position[:, None, :]

    @cached_property
    def leader_distance(self) -> np.ndarray:
        """``|r_i - r_vl|``, shape (B, A)."""
        return np.sqrt(np.sum(self.leader_offset**2, axis=-1))

    def subset(self, keep: np.ndarray) -> "StepContext":
        """The same step restricted to candidates ``keep`` (computed caches included)."""
        other = object.__new__(StepContext)
        for key, value in self.__dict__.items():
            if key not in self.shared and isinstance(value, np.ndarray):
                value = value[keep]
            other.__dict__[key] = value
        return other


def column(values: np.ndarray) -> np.ndarray:
    """Reshape per-candidate values ``(B,)`` to ``(B, 1, 1)`` for broadcasting."""
    return values[:, None, None]
