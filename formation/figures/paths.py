"""Agents' and leader's paths (the paper's Fig. 5) with formation snapshots (Fig. 1).

Two panels: the whole run, and a zoom on the avoidance phase (the steps
during which some agent is near an obstacle), so a slow design's long tail
does not hide the passage. A 3-D run gets a 3-D view as its first panel; the
zoom is the x-y view. The first panel's legend names the leader, the
obstacle and the agents (colour and marker); the zoom's legend explains the
markers: start, end, gain switch, settled, closest approach, snapshots.
"""

from __future__ import annotations

from typing import Sequence

from formation.figures.canvas import (LEADER_COLOR, Timeline, agent_style, draw_obstacles_2d, format_seconds,
                     index_at, new_figure, obstacle_center, obstacle_clearance, obstacle_radius,
                     timeline)

MARKS_EVERY = 40
"""Draw an agent's marker on its path every this many recorded steps."""


def plot_paths(trace, scenario, settling_time: float | None = None,
               snapshots: Sequence[float] | None = None, title: str | None = None):
    """Paths of the agents and the virtual leader around the obstacles.

    Parameters
    ----------
    trace : Trace
        A recorded run (``simulate(..., record=True).traces[i]``): positions
        ``(T, A, D)``, leader positions ``(T, D)``, modes ``(T,)``.
    scenario : Scenario
        The scenario simulated (obstacles, settling metric).
    settling_time : float, optional
        The run's ``settling_time`` in s, to mark the settled instant.
    snapshots : sequence of float, optional
        Times (s) at which to draw the formation (agents joined around the
        leader); default: start, gain switch, closest approach to an
        obstacle and settled instant.
    title : str, optional
        Figure title; default names the scenario.

    Returns
    -------
    matplotlib.figure.Figure
        ``axes[0]`` the whole run (3-D for 3-D runs), ``axes[1]`` the
        avoidance zoom (x-y) when the scenario has obstacles.
    """
    dim = trace.positions.shape[2]
    line = timeline(trace, scenario, settling_time)
    closest = closest_obstacle_approach(trace, scenario.model.obstacles)
    times = default_snapshots(line, closest) if snapshots is None else list(snapshots)
    window = avoidance_window(trace, scenario.model.obstacles, line.switch)
    fig = new_figure((12.5, 6.0) if window is not None else (6.8, 6.0))
    columns = 2 if window is not None else 1
    if dim == 3:
        whole = fig.add_subplot(1, columns, 1, projection="3d")
        _draw_3d(whole, trace, scenario)
    else:
        whole = fig.add_subplot(1, columns, 1)
        _draw_2d(whole, trace, scenario, line, times, closest, markers=False)
        whole.set_title(f"whole run, 0 - {trace.time[-1]:.1f} s")
    whole.legend(loc="best", fontsize="small")
    if window is not None:
        zoom = fig.add_subplot(1, columns, 2)
        _draw_2d(zoom, trace, scenario, line, times, closest, markers=True)
        (x0, x1), (y0, y1) = window.limits
        zoom.set_xlim(x0, x1)
        zoom.set_ylim(y0, y1)
        view = " (x-y view)" if dim == 3 else ""
        zoom.set_title(f"avoidance phase{view}: t = {window.start:.1f} - {window.stop:.1f} s")
        zoom.legend(loc="best", fontsize="small")
    fig.suptitle(title or f"{scenario.name}: agent and leader paths")
    return fig


class Window:
    """The avoidance zoom: a time span and the x-y limits that show it."""

    def __init__(self, start: float, stop: float, limits):
        self.start, self.stop, self.limits = start, stop, limits


def avoidance_window(trace, obstacles, start: float | None = None,
                     margin: float = 1.0) -> Window | None:
    """From ``start`` (the gain switch) to the last step with an agent near an obstacle.

    *Near* is within ``margin`` obstacle radii of its surface. Returns the
    x-y box (padded, square) holding the obstacles and every agent and leader
    position of that span; ``None`` without obstacles.
    """
    import numpy as np

    if not obstacles:
        return None
    steps = len(trace.time)
    near = np.zeros(steps, dtype=bool)
    for index, obstacle in enumerate(obstacles):
        clearance = obstacle_clearance(trace, index, obstacle)          # (T, A)
        radius = obstacle_radius(trace, index, obstacle)
        near |= np.any(clearance < margin * max(radius, 1.0), axis=1)
    index = np.flatnonzero(near)
    if index.size == 0:
        index = np.arange(steps)
    first = index[0] if start is None else min(index[0], index_at(trace, start))
    span = slice(first, index[-1] + 1)
    points = [trace.positions[span, :, :2].reshape(-1, 2), trace.leader_position[span, :2]]
    for index, obstacle in enumerate(obstacles):
        r = obstacle_radius(trace, index, obstacle)
        for t in (trace.time[span.start], trace.time[span.stop - 1]):
            c = obstacle_center(obstacle, float(t))
            if c is not None:
                points.append(np.array([c - r, c + r]))
    cloud = np.vstack(points)
    low, high = cloud.min(axis=0), cloud.max(axis=0)
    half = 0.55 * max(float(np.max(high - low)), 1.0)
    middle = (low + high) / 2
    limits = ((middle[0] - half, middle[0] + half), (middle[1] - half, middle[1] + half))
    return Window(float(trace.time[span.start]), float(trace.time[span.stop - 1]), limits)


def closest_obstacle_approach(trace, obstacles):
    """``(time, agent, clearance)`` of the smallest clearance to any obstacle, or ``None``."""
    import numpy as np

    best = None
    for index, obstacle in enumerate(obstacles):
        clearance = obstacle_clearance(trace, index, obstacle)   # (T, A)
        step, agent = np.unravel_index(int(np.argmin(clearance)), clearance.shape)
        if best is None or clearance[step, agent] < best[2]:
            best = (float(trace.time[step]), int(agent), float(clearance[step, agent]))
    return best


def default_snapshots(line: Timeline, closest) -> list[float]:
    """Start, gain switch, closest obstacle approach and settled instant (those that happened)."""
    times = [0.0, line.switch, closest[0] if closest else None, line.settled or line.end]
    unique: list[float] = []
    for t in times:
        if t is not None and all(abs(t - u) > 1.0 for u in unique):
            unique.append(t)
    return sorted(unique)


def _draw_2d(ax, trace, scenario, line: Timeline, snapshots, closest, markers: bool) -> None:
    draw_obstacles_2d(ax, scenario.model.obstacles, None if markers else "obstacle",
                      t=closest[0] if closest else 0.0, trace=trace)
    leader = trace.leader_position
    ax.plot(leader[:, 0], leader[:, 1], "--", color=LEADER_COLOR, linewidth=1.5,
            label=None if markers else "virtual leader")
    agents = trace.positions.shape[1]
    for agent in range(agents):
        style = agent_style(agent)
        path = trace.positions[:, agent, :]
        ax.plot(path[:, 0], path[:, 1], color=style["color"], linewidth=1.2, marker=style["marker"],
                markersize=4, markevery=MARKS_EVERY, label=None if markers else f"agent {agent + 1}")
        ax.plot(path[0, 0], path[0, 1], marker=style["marker"], markersize=7, markerfacecolor="white",
                markeredgecolor=style["color"], linestyle="none", zorder=4)
        ax.plot(path[-1, 0], path[-1, 1], marker=style["marker"], markersize=8, color=style["color"],
                markeredgecolor="black", linestyle="none", zorder=4)
    _draw_snapshots(ax, trace, snapshots, label=markers)
    _draw_instants(ax, trace, line, closest, label=markers)
    if markers:  # legend entries for the start and end markers (hollow / filled, black edge)
        ax.plot([], [], "o", markerfacecolor="white", markeredgecolor="0.2", label="start (hollow)")
        ax.plot([], [], "o", color="0.5", markeredgecolor="black",
                label=f"end at {trace.time[-1]:.1f} s (filled)")
    ax.set(xlabel="x [m]", ylabel="y [m]")
    ax.set_aspect("equal", adjustable="datalim" if not markers else "box")
    ax.grid(True, alpha=0.3)


def _draw_snapshots(ax, trace, times, label: bool) -> None:
    """The formation at each time: agents joined in angular order around their centroid."""
    import numpy as np

    for k, t in enumerate(times):
        i = index_at(trace, t)
        points = trace.positions[i, :, :2]
        centre = points.mean(axis=0)
        order = np.argsort(np.arctan2(points[:, 1] - centre[1], points[:, 0] - centre[0]))
        ring = points[np.append(order, order[0])]
        ax.plot(ring[:, 0], ring[:, 1], "-", color="0.3", linewidth=0.8, alpha=0.7, zorder=3,
                label="formation snapshot" if label and k == 0 else None)
        ax.plot(*trace.leader_position[i, :2], "o", color=LEADER_COLOR, markersize=3, zorder=3)
        if label:
            ax.annotate(f"{trace.time[i]:.1f} s", points[order[0]], textcoords="offset points",
                        xytext=(4, 4), fontsize="x-small", color="0.25")


def _draw_instants(ax, trace, line: Timeline, closest, label: bool) -> None:
    """The leader's position at the gain switch and the settled instant; the closest approach."""
    leader = trace.leader_position
    if line.switch is not None:
        ax.plot(*leader[index_at(trace, line.switch), :2], "*", color="black", markersize=13, zorder=5,
                label=f"gain switch at {format_seconds(line.switch)}" if label else None)
    if line.settled is not None:
        ax.plot(*leader[index_at(trace, line.settled), :2], "P", color="black", markersize=10, zorder=5,
                label=f"settled at {format_seconds(line.settled)}" if label else None)
    if closest is not None:
        t, agent, clearance = closest
        ax.plot(*trace.positions[index_at(trace, t), agent, :2], "x", color="black", markersize=10,
                markeredgewidth=2, zorder=5,
                label=(f"closest to obstacle: agent {agent + 1}, {clearance:.2f} m at {t:.1f} s"
                       if label else None))


def _draw_3d(ax, trace, scenario) -> None:
    import numpy as np

    z_low = float(min(trace.positions[..., 2].min(), trace.leader_position[:, 2].min()))
    z_high = float(max(trace.positions[..., 2].max(), trace.leader_position[:, 2].max()))
    if z_high - z_low < 1.0:
        z_low, z_high = z_low - 0.5, z_high + 0.5
    label = "obstacle (cylinder)"
    for index, obstacle in enumerate(scenario.model.obstacles):
        center = obstacle_center(obstacle, 0.0)
        if center is None:
            continue
        radius = obstacle_radius(trace, index, obstacle)
        angle, height = np.meshgrid(np.linspace(0, 2 * np.pi, 40), np.array([z_low, z_high]))
        ax.plot_surface(center[0] + radius * np.cos(angle),
                        center[1] + radius * np.sin(angle), height,
                        color="0.6", alpha=0.35, linewidth=0, label=label)
        label = None
    leader = trace.leader_position
    ax.plot(leader[:, 0], leader[:, 1], leader[:, 2], "--", color=LEADER_COLOR, label="virtual leader")
    for agent in range(trace.positions.shape[1]):
        style = agent_style(agent)
        path = trace.positions[:, agent, :]
        ax.plot(path[:, 0], path[:, 1], path[:, 2], color=style["color"], marker=style["marker"],
                markersize=3, markevery=MARKS_EVERY, label=f"agent {agent + 1}")
        ax.scatter(*path[0], marker=style["marker"], facecolors="white", edgecolors=style["color"], s=30)
        ax.scatter(*path[-1], marker=style["marker"], color=style["color"], edgecolors="black", s=40)
    ax.set(xlabel="x [m]", ylabel="y [m]", zlabel="z [m]",
           title=f"whole run (3-D), 0 - {trace.time[-1]:.1f} s")
