"""When the safety filter acted in a recorded run: its intervals, counts and peaks, and a figure.

A scenario with ``controller.filter`` records, per observed step, what the
filter did to that step's command (:class:`~formation.engine.numpy_engine.Trace`'s
``filter_active``, ``filter_change``, ``filter_infeasibility`` (T, A) and
``barrier`` (T,), the step context's fields of those names). Row ``k`` is
the command held from ``time[k]`` to ``time[k] + dt``. An *interval* is a
run of consecutive steps on which the filter changed at least one agent's
command; it is reported by the times of its first and last step.

The counts are the trace's; where the run's JSON has the filter metrics
(``filter_active_steps``, ``filter_peak_change``, ...) those are the values
quoted, and they are the same numbers (tested).
"""

from __future__ import annotations

from formation.figures.canvas import agent_style, new_figure

FILTER_FIGURE = "filter.png"
#: intervals listed by name in a report line before "and N more"
SHOWN_INTERVALS = 6


def filter_activity(trace, row: dict | None = None) -> dict | None:
    """What the safety filter did over a recorded run; ``None`` when the run recorded no filter.

    Parameters
    ----------
    trace : Trace
        With ``filter_active`` etc. (``None`` there: no filter, or a trajectory
        written before the filter was recorded).
    row : dict, optional
        The run's JSON object: its filter metrics are the values quoted.

    Returns
    -------
    dict or None
        ``active_steps`` (steps on which some agent's command changed),
        ``steps`` (observed), ``agent_steps`` (per agent), ``first`` and
        ``last`` (times of the first and last such step, s; ``None`` when it
        never acted), ``intervals`` (``[start, end, steps]`` of each run of
        consecutive active steps), ``peak_change`` (``{"value", "time",
        "agent"}``, m/s^2, the largest change to what an agent got),
        ``mean_change`` (over the changed agent-steps, m/s^2),
        ``infeasible_steps``, ``peak_infeasibility`` (``{"value", "time",
        "agent"}`` or ``None``), ``min_barrier`` (``{"value", "time"}``, m, or
        ``None``), ``never`` (true when it never acted) and ``recorded`` (true).
    """
    import numpy as np

    if getattr(trace, "filter_active", None) is None:
        return None
    row = row or {}
    time = np.asarray(trace.time, dtype=float)
    active = np.asarray(trace.filter_active, dtype=bool)
    change = np.asarray(trace.filter_change, dtype=float)
    infeasibility = np.asarray(trace.filter_infeasibility, dtype=float)
    barrier = np.asarray(trace.barrier, dtype=float)
    stepwise = active.any(axis=1)
    steps = np.flatnonzero(stepwise)
    intervals = []
    if len(steps):
        breaks = np.flatnonzero(np.diff(steps) > 1)
        starts = np.concatenate([[steps[0]], steps[breaks + 1]])
        ends = np.concatenate([steps[breaks], [steps[-1]]])
        intervals = [[float(time[a]), float(time[b]), int(b - a + 1)] for a, b in zip(starts, ends)]
    out = {"active_steps": _quoted(row, "filter_active_steps", len(steps), int),
           "steps": len(time),
           "agent_steps": [int(n) for n in active.sum(axis=0)],
           "first": intervals[0][0] if intervals else None,
           "last": intervals[-1][1] if intervals else None,
           "intervals": intervals,
           "never": not len(steps), "recorded": True}
    out["peak_change"] = _peak(change, time, row, "filter_peak_change") if len(steps) else None
    changed = change[active]
    out["mean_change"] = _quoted(row, "filter_mean_change",
                                 float(changed.mean()) if changed.size else None, float)
    infeasible = np.flatnonzero((infeasibility > 0.0).any(axis=1))
    out["infeasible_steps"] = _quoted(row, "filter_infeasible_steps", len(infeasible), int)
    out["peak_infeasibility"] = (_peak(infeasibility, time, row, "filter_peak_infeasibility")
                                 if len(infeasible) else None)
    known = np.flatnonzero(np.isfinite(barrier))
    if len(known):
        step = known[int(np.argmin(barrier[known]))]
        out["min_barrier"] = {"value": _quoted(row, "min_barrier", float(barrier[step]), float),
                              "time": float(time[step])}
    else:
        out["min_barrier"] = None
    return out


def _quoted(row: dict, name: str, value, kind):
    """The run's JSON value of ``name`` when it has one (the metric), else ``value``."""
    found = row.get(name)
    if found is None or (isinstance(found, float) and found != found):
        return value
    return kind(found)


def _peak(values, time, row, name) -> dict:
    import numpy as np

    step, agent = np.unravel_index(int(np.argmax(values)), values.shape)
    return {"value": _quoted(row, name, float(values[step, agent]), float),
            "time": float(time[step]), "agent": int(agent) + 1}


def describe(activity: dict | None) -> str:
    """One line: ``active on 105 of 409 steps, in 2 intervals: t = 2.6-4.6 s, 16.6-24.9 s``.

    ``the filter never acted`` when it did not; ``no safety filter`` for ``None``.
    """
    if activity is None:
        return "no safety filter"
    if activity["never"]:
        return f"the filter never acted (over {activity['steps']} steps)"
    intervals = activity["intervals"]
    shown = ", ".join(f"{a:.1f}-{b:.1f} s" if b > a else f"{a:.1f} s"
                      for a, b, _ in intervals[:SHOWN_INTERVALS])
    more = (f" and {len(intervals) - SHOWN_INTERVALS} more" if len(intervals) > SHOWN_INTERVALS
            else "")
    count = "1 interval" if len(intervals) == 1 else f"{len(intervals)} intervals"
    return (f"active on {activity['active_steps']} of {activity['steps']} steps, in {count}: "
            f"t = {shown}{more}")


def filter_figure(trace, activity: dict | None = None):
    """Each agent's change to its command (m/s^2) and the step's lowest barrier (m) against time,
    the intervals in which the filter acted shaded.

    Returns
    -------
    matplotlib.figure.Figure
    """
    import numpy as np

    activity = activity if activity is not None else filter_activity(trace)
    if activity is None:
        raise ValueError("the trace recorded no safety filter")
    fig = new_figure((8.0, 5.0))
    top, bottom = fig.subplots(2, 1, sharex=True)
    time = np.asarray(trace.time, dtype=float)
    dt = float(time[1] - time[0]) if len(time) > 1 else 0.0
    for ax in (top, bottom):
        for start, end, _ in activity["intervals"]:
            ax.axvspan(start, end + dt, color="C1", alpha=0.15, linewidth=0)
    change = np.asarray(trace.filter_change, dtype=float)
    for agent in range(change.shape[1]):
        style = agent_style(agent)
        top.plot(time, change[:, agent], drawstyle="steps-post", color=style["color"],
                 linewidth=1.0, label=f"agent {agent + 1}")
    top.set_ylabel("change to the command [m/s^2]")
    title = ("safety filter: " + describe(activity)).replace(", in ", ",\nin ", 1)
    top.set_title(title, fontsize=9)
    if change.shape[1]:
        top.legend(fontsize=8, loc="upper right")
    bottom.plot(time, np.asarray(trace.barrier, dtype=float), color="0.2", linewidth=1.0,
                label="lowest barrier of the step")
    bottom.axhline(0.0, color="C3", linewidth=0.8, linestyle="--", label="barrier 0 (margin)")
    bottom.set_ylabel("barrier [m]")
    bottom.set_xlabel("time [s]")
    bottom.legend(fontsize=8, loc="upper right")
    finite = np.asarray(trace.barrier, dtype=float)
    finite = finite[np.isfinite(finite)]
    if finite.size and finite.max() > 20.0 * max(abs(finite.min()), 1.0):
        bottom.set_yscale("symlog", linthresh=1.0)
        bottom.set_ylim(bottom=min(1.2 * float(finite.min()), -0.2))
    return fig
