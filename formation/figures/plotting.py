"""The toolkit's figures, one import away.

Paths with snapshots and an avoidance zoom (Figs. 1 and 5), the settling
error of one or more designs (Fig. 4), convergence (Figs. 6 and 7) and the
Pareto front; the implementations live in :mod:`formation.figures`. Figures
are built on matplotlib's Agg canvas without touching pyplot's global state,
so plotting works headless and never changes an interactive user's backend.
matplotlib and numpy are imported inside the functions.
"""

from __future__ import annotations

from formation.figures.canvas import AGENT_COLORS, axes_or_new as _axes
from formation.figures.convergence import convergence_figure, plot_convergence
from formation.figures.error import error_figure, plot_error
from formation.figures.paths import plot_paths
from formation.output import save_figure

__all__ = ["plot_paths", "plot_error", "error_figure", "plot_convergence", "convergence_figure",
           "plot_front", "save_figure", "AGENT_COLORS"]


def plot_front(front, scenario, marked=(), ax=None):
    """The Pareto front of the first two objectives, knee named, other designs marked.

    Parameters
    ----------
    front : formation.studies.pareto.front.Front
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
