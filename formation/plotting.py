"""The paper's figures from recorded runs: paths (Fig. 5) and settling error (Fig. 4).

Figures are built on matplotlib's Agg canvas without touching pyplot's
global state, so plotting works headless and never changes an interactive
user's backend. Pass ``ax`` to draw into an axes of your own figure instead.
matplotlib and numpy are imported inside the functions.
"""

from __future__ import annotations

from typing import Sequence

from .output import save_figure

__all__ = ["plot_paths", "plot_error", "save_figure"]

AGENT_COLORS = ("C0", "C1", "C2", "C4", "C5", "C6", "C7", "C8", "C9")
"""Colour cycle of the agents; red (``C3``) is left to the virtual leader."""


def _axes(ax, size: tuple[float, float]):
    """``ax`` itself, or the axes of a new Agg figure of ``size`` inches."""
    if ax is not None:
        return ax
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=size, layout="constrained")
    FigureCanvasAgg(fig)
    return fig.add_subplot()


def plot_paths(trace, scenario, ax=None):
    """Agents' and virtual leader's paths around the obstacles (the paper's Fig. 5).

    Parameters
    ----------
    trace : Trace
        A recorded run (``simulate(..., record=True).traces[i]``).
    scenario : Scenario
        The scenario simulated; its obstacles with a ``center`` and ``radius``
        are drawn as filled circles.
    ax : matplotlib.axes.Axes, optional
        Draw here; a new figure is made otherwise.

    Returns
    -------
    matplotlib.figure.Figure
        The figure holding the axes. In 3-D the x-y projection is drawn.
    """
    ax = _axes(ax, (6.4, 6.0))
    _draw_obstacles(ax, scenario.model.obstacles)
    leader = trace.leader_position
    ax.plot(leader[:, 0], leader[:, 1], "--", color="red", linewidth=1.5, label="virtual leader")
    ax.plot(leader[0, 0], leader[0, 1], "s", color="red", markersize=5)
    for agent in range(trace.positions.shape[1]):
        path = trace.positions[:, agent, :]
        color = AGENT_COLORS[agent % len(AGENT_COLORS)]
        ax.plot(path[:, 0], path[:, 1], color=color, linewidth=1.2, label=f"agent {agent + 1}")
        ax.plot(path[0, 0], path[0, 1], "o", color=color, markersize=5)
    projection = " (x-y projection)" if trace.positions.shape[2] > 2 else ""
    ax.set(xlabel="x [m]", ylabel="y [m]", title=f"{scenario.name}: agent and leader paths{projection}")
    ax.set_aspect("equal", adjustable="datalim")
    ax.grid(True, alpha=0.3)
    ax.legend(loc="best", fontsize="small")
    return ax.figure


def _draw_obstacles(ax, obstacles) -> None:
    from matplotlib.patches import Circle

    drawn = False
    for obstacle in obstacles:
        center = getattr(obstacle, "center", None)
        if center is None:
            continue  # a geometry without a centre and radius has no circle to draw
        ax.add_patch(Circle(tuple(center[:2]), obstacle.radius, facecolor="0.6", edgecolor="0.3",
                            alpha=0.6, label=None if drawn else "obstacle"))
        drawn = True


def plot_error(traces: Sequence, labels: Sequence[str], tolerance: float | None, ax=None,
               unit: str = "m/s"):
    """Settling error signal against time for one or more runs (the paper's Fig. 4).

    A dashed vertical line in each run's colour marks its first switch out of
    the first (cruise) gain mode.

    Parameters
    ----------
    traces : sequence of Trace
        Recorded runs; each one's ``error`` is drawn against its ``time``.
    labels : sequence of str
        One legend label per trace.
    tolerance : float or None
        The settling tolerance, drawn as a horizontal line; ``None`` for none.
    ax : matplotlib.axes.Axes, optional
        Draw here; a new figure is made otherwise.
    unit : str
        Unit of the error signal, for the axis label.

    Returns
    -------
    matplotlib.figure.Figure

    Raises
    ------
    ValueError
        ``traces`` and ``labels`` differ in length.
    """
    import numpy as np

    if len(traces) != len(labels):
        raise ValueError(f"expected one label per trace, got {len(labels)} for {len(traces)}")
    ax = _axes(ax, (7.0, 4.2))
    switch_label = "gain switch"
    for index, (trace, label) in enumerate(zip(traces, labels)):
        color = AGENT_COLORS[index % len(AGENT_COLORS)]
        error = np.where(trace.error > 0.0, trace.error, np.nan)  # a log axis shows no zeros
        ax.plot(trace.time, error, color=color, label=label)
        switched = np.flatnonzero(trace.mode > 0)
        if switched.size:
            ax.axvline(trace.time[switched[0]], color=color, linestyle="--", linewidth=0.8,
                       alpha=0.6, label=switch_label)
            switch_label = None  # one legend entry for every run's switch
    if tolerance is not None:
        ax.axhline(tolerance, color="black", linestyle=":", linewidth=1.2,
                   label=f"tolerance {tolerance:g} {unit}".rstrip())
    ax.set_yscale("log")
    ylabel = f"formation error [{unit}]" if unit else "formation error"
    ax.set(xlabel="time [s]", ylabel=ylabel, title="Settling error")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(loc="best", fontsize="small")
    return ax.figure


def plot_convergence(histories: dict, metric: str, penalty: float = 1e9, ax=None):
    """Best objective so far against evaluations (the paper's Figs. 6 and 7).

    Parameters
    ----------
    histories : dict of str to list of ndarray
        Method name -> one best-so-far curve (shape (evaluations,)) per seed.
    metric : str
        The objective's name, for the y label.
    penalty : float
        Values at or above this (penalised failures) are left off the chart.

    Returns
    -------
    Figure
        One line per method (median over seeds) with a min-max band.
    """
    import numpy as np

    ax = _axes(ax, (7.0, 4.5))
    for name, runs in histories.items():
        length = min(len(h) for h in runs)
        stack = np.array([h[:length] for h in runs], dtype=np.float64)
        stack[stack >= penalty] = np.nan
        x = np.arange(1, length + 1)
        with np.errstate(all="ignore"):
            import warnings

            with warnings.catch_warnings():
                warnings.simplefilter("ignore", RuntimeWarning)
                middle = np.nanmedian(stack, axis=0)
                low, high = np.nanmin(stack, axis=0), np.nanmax(stack, axis=0)
        line, = ax.plot(x, middle, label=name)
        ax.fill_between(x, low, high, alpha=0.2, color=line.get_color())
    ax.set_xscale("log")
    ax.set_xlabel("evaluations")
    ax.set_ylabel(f"best {metric} so far")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend()
    return ax.figure


def plot_front(front, scenario, marked=(), ax=None):
    """The Pareto front of the first two objectives, knee named, other designs marked.

    Parameters
    ----------
    front : formation.pareto.Front
    scenario : Scenario
        For the metrics' units.
    marked : sequence of (str, dict)
        Label and simulated result row (metric name -> value) of designs to
        mark, e.g. the paper's optima and a single-objective best.

    Returns
    -------
    Figure
    """
    ax = _axes(ax, (7.0, 5.0))
    units = {m.result_name: m.unit for m in scenario.model.all_metrics}
    x_name, y_name = front.objectives[:2]
    x, y = front.values[:, 0], front.values[:, 1]
    ax.plot(x, y, "o-", color="C0", markersize=4, linewidth=1, label=f"front ({len(x)} designs)")
    if front.knee >= 0:
        ax.plot(x[front.knee], y[front.knee], "*", color="C3", markersize=14, label="knee")
        ax.annotate(f"knee #{front.knee}", (x[front.knee], y[front.knee]), textcoords="offset points",
                    xytext=(8, -12))
    markers = "sD^vP"
    for k, (label, row) in enumerate(marked):
        if row.get(x_name) is None or row.get(y_name) is None:
            continue
        ax.plot(row[x_name], row[y_name], markers[k % len(markers)], markersize=8,
                markerfacecolor="none", markeredgewidth=1.5, color=f"C{(k + 4) % 10}", label=label)
    ax.set_xlabel(f"{x_name} [{units.get(x_name, '-')}]")
    ax.set_ylabel(f"{y_name} [{units.get(y_name, '-')}]")
    ax.set_xscale("log")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize="small")
    ax.set_title(f"{scenario.name}: {len(x)} non-dominated feasible designs")
    return ax.figure
