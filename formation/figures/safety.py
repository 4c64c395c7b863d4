"""Safety summary of a recorded run: closest approaches and when, saturation, peak speed, and
when the safety filter acted.

The values (closest agent pair, closest obstacle approach, saturated
agent-steps, peak speed) are the run's metrics, exactly as its JSON reports
them; the trace adds *when* and *who*. The speed limit is the limits
component's ``max_speed`` when it declares one.
"""

from __future__ import annotations

from formation.figures.canvas import obstacle_clearance
from formation.figures.filter_activity import filter_activity

SAFETY_FILE = "safety.json"


def safety_summary(trace, scenario, row: dict) -> dict:
    """Closest approaches (value, time, agents), saturation count and peak speed against the limit.

    Parameters
    ----------
    trace : Trace
        The recorded run: positions ``(T, A, D)``, velocities ``(T, A, D)``, time ``(T,)``.
    scenario : Scenario
        The scenario simulated (obstacles, limits, checks).
    row : dict
        The run's JSON object (``SimulationResult.row``): the values reported.

    Returns
    -------
    dict
        ``min_agent_distance``: ``{"value", "time", "agents", "limit"}``;
        ``min_obstacle_distance``: ``{"value", "time", "agent", "limit"}``;
        ``saturated_steps``: ``{"value", "agent_steps", "share"}``;
        ``peak_speed``: ``{"value", "time", "agent", "limit"}``; ``None`` where
        the scenario has no such metric. Times in s, distances in m, speeds m/s.
        ``filter``: when the safety filter acted
        (:func:`~formation.figures.filter_activity.filter_activity`), ``None``
        when the run recorded no filter.
    """
    import numpy as np

    positions, velocities, time = trace.positions, trace.velocities, trace.time
    summary: dict = {"steps": int(len(time)), "duration": float(time[-1]) if len(time) else 0.0}
    limits = _check_limits(scenario)
    if row.get("min_agent_distance") is not None and positions.shape[1] > 1:
        offsets = positions[:, :, None, :] - positions[:, None, :, :]
        distance = np.sqrt(np.sum(offsets**2, axis=-1))
        agents = positions.shape[1]
        distance[:, np.arange(agents), np.arange(agents)] = np.inf
        step, i, j = np.unravel_index(int(np.argmin(distance)), distance.shape)
        summary["min_agent_distance"] = {"value": row["min_agent_distance"], "time": float(time[step]),
                                         "agents": sorted([int(i) + 1, int(j) + 1]),
                                         "limit": limits.get("agent-separation")}
    else:
        summary["min_agent_distance"] = None
    summary["min_obstacle_distance"] = _obstacle(trace, scenario, row, limits.get("obstacle-clearance"))
    if row.get("saturated_steps") is not None:
        total = int(positions.shape[0] * positions.shape[1])
        summary["saturated_steps"] = {"value": row["saturated_steps"], "agent_steps": total,
                                      "share": row["saturated_steps"] / total if total else 0.0,
                                      "max_acceleration": getattr(scenario.model.limits,
                                                                  "max_acceleration", None)}
    else:
        summary["saturated_steps"] = None
    if row.get("peak_speed") is not None:
        speed = np.sqrt(np.sum(velocities**2, axis=-1))
        step, agent = np.unravel_index(int(np.argmax(speed)), speed.shape)
        limit = getattr(scenario.model.limits, "max_speed", None)
        summary["peak_speed"] = {"value": row["peak_speed"], "time": float(time[step]),
                                 "agent": int(agent) + 1, "limit": limit,
                                 "over_limit": None if limit is None else bool(row["peak_speed"] > limit + 1e-9)}
    else:
        summary["peak_speed"] = None
    summary["filter"] = filter_activity(trace, row)
    if summary["filter"] is None and getattr(scenario.model, "filter", None) is not None:
        summary["filter"] = {"recorded": False}      # a trajectory written without the record
    return summary


def _obstacle(trace, scenario, row, limit):
    import numpy as np

    if row.get("min_obstacle_distance") is None or not scenario.model.obstacles:
        return None
    best = None
    for index, obstacle in enumerate(scenario.model.obstacles):
        clearance = obstacle_clearance(trace, index, obstacle)
        step, agent = np.unravel_index(int(np.argmin(clearance)), clearance.shape)
        if best is None or clearance[step, agent] < best[0]:
            best = (float(clearance[step, agent]), float(trace.time[step]), int(agent) + 1, index)
    return {"value": row["min_obstacle_distance"], "time": best[1], "agent": best[2],
            "obstacle": best[3], "limit": limit}


def _check_limits(scenario) -> dict:
    """The floors of the built-in checks by check name (``agent-separation`` -> 2.0 m)."""
    floors = {}
    for check in scenario.model.checks:
        for attribute in ("min_distance", "min_clearance"):
            if hasattr(check, attribute):
                floors[getattr(check, "name", type(check).__name__)] = float(getattr(check, attribute))
    return floors
