"""Best objective so far against evaluations (the paper's Figs. 6 and 7).

Log-log axes. A run's best value is a *failure* while no evaluation so far
has succeeded: the penalty (1e10 in the paper's scenario) or a never-settled
run's settling time counted up to the horizon (3000 s). Failures are not
plotted as values (they would stretch the axis past everything of interest);
they are drawn as a band of triangles along the top edge, explained in the
legend. The scenario's published results are horizontal reference lines.
"""

from __future__ import annotations

import warnings

from formation.figures.canvas import axes_or_new, design_color, metric_units

REFERENCE_COLORS = ("black", "C3", "0.45", "C9")
REFERENCE_STYLES = ("--", ":", "-.", (0, (6, 2)))

UNSETTLED_SHARE = 0.9
"""Without an objective cap, a settling time above this share of the horizon counts as never settled."""


def plot_convergence(histories: dict, metric: str, penalty: float = 1e9, ax=None, *,
                     unit: str = "", failure_from: float | None = None,
                     references: list[tuple[str, float]] = (), title: str | None = None):
    """Median best-so-far curve per method over its seeds, min-max band, failures on top.

    Parameters
    ----------
    histories : dict of str to list of ndarray
        Method name -> one best-so-far curve ``(evaluations,)`` per seed.
    metric : str
        The objective's name, for the y label.
    penalty : float
        Values at or above this are failures.
    ax : matplotlib.axes.Axes, optional
    unit : str
        Unit of the objective (``s``).
    failure_from : float, optional
        A lower threshold for failures (never-settled runs counted to the horizon).
    references : list of (str, float)
        Label and value of published results, drawn as horizontal lines.
    title : str, optional

    Returns
    -------
    matplotlib.figure.Figure
    """
    import numpy as np

    ax = axes_or_new(ax, (8.5, 5.0))
    limit = penalty if failure_from is None else min(penalty, failure_from)
    failed_any, seeds_seen = False, set()
    for index, (name, runs) in enumerate(histories.items()):
        color = design_color(index)
        length = min(len(h) for h in runs)
        stack = np.array([h[:length] for h in runs], dtype=np.float64)
        failed = ~(stack < limit)                                   # nan counts as failed
        stack[failed] = np.nan
        x = np.arange(1, length + 1)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)     # all-nan columns: no seed succeeded yet
            middle = np.nanmedian(stack, axis=0)
            low, high = np.nanmin(stack, axis=0), np.nanmax(stack, axis=0)
        seeds = len(runs)
        ax.plot(x, middle, color=color, label=f"{name} (median of {seeds} seeds)" if seeds > 1 else name)
        if seeds > 1:
            ax.fill_between(x, low, high, alpha=0.2, color=color, linewidth=0)
            seeds_seen.add(seeds)
        all_failed = np.all(failed, axis=0)
        if all_failed.any():
            failed_any = True
            ax.plot(x[all_failed], np.ones(int(all_failed.sum())), linestyle="none", marker="^",
                    color=color, markersize=4, transform=ax.get_xaxis_transform(), clip_on=False,
                    markevery=max(1, int(all_failed.sum()) // 25))
    if seeds_seen:
        ax.fill_between([], [], [], color="0.5", alpha=0.3, label="band: best to worst seed")
    if failed_any:
        ax.plot([], [], "^", color="0.3", markersize=5,
                label=f"no success yet (failed, penalty, or {metric} >= {limit:.4g} {unit}: not settled)")
    for k, (label, value) in enumerate(references):
        ax.axhline(value, color=REFERENCE_COLORS[k % len(REFERENCE_COLORS)],
                   linestyle=REFERENCE_STYLES[k % len(REFERENCE_STYLES)], linewidth=1.1,
                   label=f"published {label}: {value:g} {unit}".rstrip())
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel("evaluations")
    ax.set_ylabel(f"best {metric} so far [{unit}]" if unit else f"best {metric} so far")
    ax.set_title(title or f"Convergence: best {metric} so far")
    _plain_log_labels(ax.yaxis)
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize="small", loc="upper right")
    return ax.figure


def _plain_log_labels(axis) -> None:
    """Tick labels 40, 60, 100 instead of 4 x 10^1 on a log axis spanning less than two decades."""
    from matplotlib.ticker import LogFormatter

    axis.set_major_formatter(LogFormatter(labelOnlyBase=False, minor_thresholds=(2, 0.5)))
    axis.set_minor_formatter(LogFormatter(labelOnlyBase=False, minor_thresholds=(2, 0.5)))


def convergence_figure(histories: dict, scenario, title: str | None = None):
    """:func:`plot_convergence` with the scenario's unit, failure thresholds and published values.

    Parameters
    ----------
    histories : dict of str to list of ndarray
        Method name -> best-so-far curves ``(evaluations,)``, one per seed.
    scenario : Scenario
        Its objective (metric, penalty, cap), horizon and ``references``.
    title : str, optional

    Returns
    -------
    matplotlib.figure.Figure
    """
    spec = scenario.objective
    model = scenario.model
    failure_from = None
    if spec.metric == model.settling.result_name:
        horizon = model.steps * model.dt
        failure_from = spec.cap if spec.cap is not None else UNSETTLED_SHARE * horizon
    references = [(ref["label"], float(ref["published"][spec.metric]))
                  for ref in scenario.references if ref["published"].get(spec.metric) is not None]
    return plot_convergence(histories, spec.metric, spec.penalty, unit=metric_units(scenario).get(spec.metric, ""),
                            failure_from=failure_from, references=references,
                            title=title or f"{scenario.name}: best {spec.metric} so far")
