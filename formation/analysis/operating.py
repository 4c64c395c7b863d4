"""Where an analysis linearises: the operating point, and the error every step of it raises.

The leader is frozen at an *operating point* (its state at one time); with a
constant-velocity leader and the obstacles dropped the relative dynamics are
autonomous, so the analysis is exact. With an obstacle kept
(``obstacle_distance``) the obstacle is frozen at its position relative to the
leader at that moment: a frozen-time analysis.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from formation.errors import AnalysisError


def mode_index(scenario, mode: str | None) -> int:
    """Index of gain mode ``mode`` (default: ``avoidance`` if the schedule has it, else the first)."""
    modes = tuple(scenario.modes)
    if mode is None:
        mode = "avoidance" if "avoidance" in modes else modes[0]
    if mode not in modes:
        raise AnalysisError(f"--mode: expected one of {', '.join(modes)} (the schedule's modes), "
                            f"got {mode!r}")
    return modes.index(mode)


def leader_time_at_distance(model, distance: float) -> float:
    """First time the leader comes within ``distance`` of the nearest obstacle core, s.

    Raises
    ------
    AnalysisError
        No obstacle, or the leader never comes that close within the horizon.
    """
    from scipy.optimize import brentq

    if not model.obstacles:
        raise AnalysisError("--obstacle-distance: the scenario has no obstacle")
    if not np.isfinite(distance) or distance < 0:
        raise AnalysisError(f"--obstacle-distance: expected a distance >= 0 m, got {distance:g}")

    def gap(t: float) -> float:
        r, _ = model.leader.state(float(t), 1)
        return min(float(o.measure(np.asarray(r)[:, None, :], float(t),
                                   o.tunable_values({}, 1))[0][0, 0])
                   for o in model.obstacles)

    times = np.arange(model.steps + 1) * model.dt
    values = []
    for t in times:                       # scan until the leader is that close
        values.append(gap(t))
        if values[-1] <= distance:
            break
    values = np.array(values)
    if values[-1] > distance:
        raise AnalysisError(f"--obstacle-distance: the leader never comes within {distance:g} m "
                            f"of an obstacle (closest {values.min():.4g} m)")
    k = len(values) - 1
    if k == 0:
        raise AnalysisError(f"--obstacle-distance: the leader starts {values[0]:.4g} m from the "
                            f"nearest obstacle, already within {distance:g} m; expected a distance "
                            f"it reaches on its way (below {values[0]:.4g} m)")
    return float(brentq(lambda t: gap(t) - distance, times[k - 1], times[k], xtol=1e-12))


@dataclass
class OperatingPoint:
    """Where the leader is frozen and which gains and obstacles act.

    Attributes
    ----------
    mode : int
        Gain mode index.
    mode_name : str
    t : float
        Time of the leader's state, s.
    leader_position, leader_velocity : ndarray, shape (D,)
    obstacles : list
        The obstacles kept (empty: dropped).
    obstacle_distance : float or None
        The leader's distance to the nearest obstacle core when kept, m.
    """

    mode: int
    mode_name: str
    t: float
    leader_position: np.ndarray
    leader_velocity: np.ndarray
    obstacles: list = field(default_factory=list)
    obstacle_distance: float | None = None


def operating_point(scenario, mode: str | None = None, obstacle_distance: float | None = None,
                    t: float | None = None) -> OperatingPoint:
    """The operating point of an analysis.

    Parameters
    ----------
    scenario : Scenario
    mode : str, optional
        Gain mode (default: ``avoidance`` if there is one).
    obstacle_distance : float, optional
        Keep the obstacles, frozen with the leader this far from the nearest
        core (the first time it gets that close); ``None`` drops them.
    t : float, optional
        Time of the leader's state (default 0, or the time of
        ``obstacle_distance``).
    """
    model = scenario.model
    index = mode_index(scenario, mode)
    obstacles: list = []
    if obstacle_distance is not None:
        obstacles = list(model.obstacles)
        if t is None:
            t = leader_time_at_distance(model, float(obstacle_distance))
    t = 0.0 if t is None else float(t)
    r, v = model.leader.state(t, 1)
    return OperatingPoint(index, scenario.modes[index], t, np.array(r[0], dtype=np.float64),
                          np.array(v[0], dtype=np.float64), obstacles,
                          None if obstacle_distance is None else float(obstacle_distance))


def initial_offsets(scenario) -> np.ndarray:
    """The scenario's initial positions relative to the leader at t = 0, (A, D)."""
    model = scenario.model
    r, _ = model.leader.state(0.0, 1)
    positions = np.asarray(model.initial_positions, dtype=np.float64)
    if positions.ndim == 3:
        positions = positions[0]
    return positions - np.asarray(r[0])
