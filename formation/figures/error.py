"""Settling error against time for one or more designs (the paper's Fig. 4).

For each run: the error curve, a dotted line where the settling metric's
clock starts (the gain switch in the paper's scenarios), a filled dot at the
settled instant (clock start + settling time), and the settling time itself
in the legend, so the reader sees that a 141.9 s settling time ends at
144.8 s because the clock started at the 2.9 s switch.
"""

from __future__ import annotations

from typing import Sequence

from formation.figures.canvas import axes_or_new, design_color, settling_parameter, timeline

CLOCK_RULES = {
    "paper-settling": ("counted from the gain switch: steps in avoidance mode with the error at or "
                       "above the tolerance, until it is below after the leader passed the obstacle"),
    "hold-band-settling": ("from the clock start to the entry into the band, once the error stayed "
                           "below the tolerance for the hold time after the leader passed the obstacle"),
}
"""How each built-in settling metric counts, for the figure's note."""


def plot_error(traces: Sequence, labels: Sequence[str], tolerance: float | None, ax=None,
               unit: str = "m/s", settling_times: Sequence[float | None] | None = None,
               scenario=None):
    """Settling error signal against time for one or more runs.

    Parameters
    ----------
    traces : sequence of Trace
        Recorded runs; each one's ``error`` ``(T,)`` is drawn against ``time`` ``(T,)``.
    labels : sequence of str
        One legend label per trace.
    tolerance : float or None
        The settling tolerance, drawn as a horizontal line; ``None`` for none.
    ax : matplotlib.axes.Axes, optional
        Draw here; a new figure is made otherwise.
    unit : str
        Unit of the error signal, for the axis label.
    settling_times : sequence of float or None, optional
        Each run's ``settling_time`` (s); with ``scenario``, the clock start and
        the settled instant are marked and the settling time is in the legend.
    scenario : Scenario, optional
        The scenario simulated: its settling metric says when the clock starts.

    Returns
    -------
    matplotlib.figure.Figure

    Raises
    ------
    ValueError
        ``traces`` and ``labels`` (or ``settling_times``) differ in length.
    """
    import numpy as np

    if len(traces) != len(labels):
        raise ValueError(f"expected one label per trace, got {len(labels)} for {len(traces)}")
    if settling_times is not None and len(settling_times) != len(traces):
        raise ValueError(f"expected one settling time per trace, got {len(settling_times)} "
                         f"for {len(traces)}")
    ax = axes_or_new(ax, (8.5, 5.0))
    marked = settling_times is not None and scenario is not None
    clock_label, passage_drawn = None, False
    for index, (trace, label) in enumerate(zip(traces, labels)):
        color = design_color(index)
        error = np.where(trace.error > 0.0, trace.error, np.nan)  # a log axis shows no zeros
        if not marked:
            ax.plot(trace.time, error, color=color, label=label)
            _mark_switch(ax, trace, color, first=index == 0)
            continue
        line = timeline(trace, scenario, settling_times[index])
        ax.plot(trace.time, error, color=color, label=f"{label}: {_settling_text(settling_times[index], line)}")
        if line.clock_start is not None:
            clock_label = f"clock start ({line.clock_reason})"
            ax.axvline(line.clock_start, color=color, linestyle=":", linewidth=1.2, alpha=0.9)
        if line.settled is not None:
            at = int(np.argmin(np.abs(trace.time - line.settled)))
            ax.plot(trace.time[at], trace.error[at], "o", color=color, markeredgecolor="black",
                    markersize=8, zorder=5)
        if line.passage is not None and not passage_drawn:
            ax.axvline(line.passage, color="0.4", linestyle="-.", linewidth=0.9,
                       label=f"leader passed the obstacle ({line.passage:.1f} s)")
            passage_drawn = True
    if clock_label is not None:  # neutral legend entries for every run's markers
        ax.plot([], [], ":", color="0.2", linewidth=1.2, label=f"{clock_label}, in the run's colour")
        ax.plot([], [], "o", color="0.7", markeredgecolor="black", markersize=8,
                label="settled: clock start + settling_time")
    if tolerance is not None:
        ax.axhline(tolerance, color="black", linestyle="--", linewidth=1.0,
                   label=f"tolerance {tolerance:g} {unit}".rstrip())
    ax.set_yscale("log")
    ylabel = f"formation velocity error [{unit}]" if unit else "formation error"
    title = "Settling error"
    if scenario is not None:
        title = f"{scenario.name}: settling error"
    ax.set(xlabel="time [s]", ylabel=ylabel, title=title)
    ax.grid(True, which="both", alpha=0.3)
    handles, texts = ax.get_legend_handles_labels()
    runs = [i for i, text in enumerate(texts) if _is_run(text, labels)]
    order = runs + [i for i in range(len(texts)) if i not in runs]
    note = None
    if marked:
        import textwrap

        rule = CLOCK_RULES.get(getattr(scenario.model.settling, "name", ""),
                               "as the settling metric defines it")
        note = textwrap.fill(f"settling_time: {rule}", 70)
    legend = ax.legend([handles[i] for i in order], [texts[i] for i in order], loc="upper right",
                       fontsize="small", title=note, title_fontsize="x-small")
    legend._legend_box.align = "left"
    return ax.figure


def _is_run(text: str, labels) -> bool:
    return any(text == label or text.startswith(f"{label}: ") for label in labels)


def _settling_text(value, line) -> str:
    """``settling_time 34.0 s (from 2.8 s to 36.8 s)``, or ``not settled``."""
    if line.settled is None:
        return "not settled"
    return f"settling_time {value:.1f} s (from {line.clock_start:.1f} s to {line.settled:.1f} s)"


def _mark_switch(ax, trace, color, first: bool) -> None:
    import numpy as np

    switched = np.flatnonzero(trace.mode > 0)
    if switched.size:
        ax.axvline(trace.time[switched[0]], color=color, linestyle="--", linewidth=0.8,
                   alpha=0.6, label="gain switch" if first else None)


def error_figure(scenario, traces: Sequence, labels: Sequence[str], settling_times: Sequence):
    """:func:`plot_error` with the scenario's tolerance, unit and clock markers.

    Parameters
    ----------
    scenario : Scenario
    traces : sequence of Trace
    labels : sequence of str
    settling_times : sequence of float or None
        Each run's ``settling_time`` (s), ``None`` where it did not settle.

    Returns
    -------
    matplotlib.figure.Figure
    """
    tolerance, unit = settling_parameter(scenario, "tolerance")
    return plot_error(traces, labels, None if tolerance is None else float(tolerance),
                      unit=unit, settling_times=settling_times, scenario=scenario)
