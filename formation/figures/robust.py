"""Figures of robust studies: the distribution of a metric over draws."""

from __future__ import annotations

import numpy as np


def plot_draw_histogram(results, labels: list[str], metric: str = "settling_time",
                        scenario: str = ""):
    """Histogram of ``metric`` over the draws of each result, failed draws counted in the legend.

    Parameters
    ----------
    results : list of RobustResult
        The same draws for each design.
    labels : list of str
    metric : str
    scenario : str
        For the title.

    Returns
    -------
    matplotlib.figure.Figure
    """
    import matplotlib

    matplotlib.use("Agg")
    from matplotlib.figure import Figure

    figure = Figure(figsize=(7.5, 4.2), layout="constrained")
    axes = figure.add_subplot()
    unit = results[0].units.get(metric, "")
    finite = [r.metrics[metric][[f is None for f in r.failure]] for r in results]
    finite = [v[np.isfinite(v)] for v in finite]
    pooled = np.concatenate(finite) if finite else np.zeros(0)
    bins = np.histogram_bin_edges(pooled, bins=min(40, max(10, len(pooled) // 8))) \
        if len(pooled) else 10
    for result, values, label in zip(results, finite, labels):
        failed = len(result) - len(values)
        worst = f", worst {values.max():.1f} {unit}" if len(values) else ""
        note = f"{failed} of {len(result)} draws failed" if failed else "no draw failed"
        axes.hist(values, bins=bins, alpha=0.55, label=f"{label} ({note}{worst})",
                  edgecolor="black", linewidth=0.4)
    axes.set_xlabel(f"{metric} [{unit}]" if unit else metric)
    axes.set_ylabel("draws")
    count = len(results[0])
    seed = results[0].seed
    drawn = f"{count} draws, seed {seed}" if seed is not None else f"{count} explicit draws"
    axes.set_title(f"{scenario}: {metric} over {drawn} (failed draws not shown)")
    axes.legend(fontsize=8)
    axes.grid(alpha=0.3)
    return figure
