"""Shared pieces of every figure: Agg figures, agent styles, a run's timeline.

A run's *timeline* is where the settling metric's clock starts (the gain
switch, or the leader's passage of the last obstacle) and when the run
settled, both derived from the recorded trace and the metric's value.
"""

from __future__ import annotations

from dataclasses import dataclass

AGENT_COLORS = ("C0", "C1", "C2", "C4", "C5", "C6", "C8", "C9", "C7")
"""Colour of agent ``i`` (cycled); red (``C3``) is left to the virtual leader."""

AGENT_MARKERS = ("o", "s", "^", "D", "v", "P", "X", "<", ">")
"""Marker of agent ``i`` (cycled), so agents differ in shape as well as colour."""

DESIGN_COLORS = ("C0", "C1", "C2", "C4", "C5", "C6", "C8", "C9", "C7")
"""Colour of design (run) ``k`` when several are overlaid."""

LEADER_COLOR = "C3"


def agent_style(agent: int) -> dict:
    """Colour and marker of agent ``agent`` (0-based) for ``Axes.plot``."""
    return {"color": AGENT_COLORS[agent % len(AGENT_COLORS)],
            "marker": AGENT_MARKERS[agent % len(AGENT_MARKERS)]}


def design_color(index: int) -> str:
    """Colour of the ``index``-th overlaid design (0-based)."""
    return DESIGN_COLORS[index % len(DESIGN_COLORS)]


def new_figure(size: tuple[float, float]):
    """A constrained-layout Agg figure of ``size`` inches, not managed by pyplot."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=size, layout="constrained")
    FigureCanvasAgg(fig)
    return fig


def axes_or_new(ax, size: tuple[float, float]):
    """``ax`` itself, or the single axes of a new figure of ``size`` inches."""
    if ax is not None:
        return ax
    return new_figure(size).add_subplot()


def metric_units(scenario) -> dict[str, str]:
    """Unit of every metric of ``scenario`` by result name (``settling_time`` -> ``s``)."""
    return {m.result_name: m.unit for m in scenario.model.all_metrics}


def settling_parameter(scenario, name: str):
    """The settling metric's parameter ``name`` and its unit, ``(None, "")`` if it has none."""
    settling = scenario.model.settling
    declared = {p.name: p for p in settling.params}
    if name not in declared:
        return None, ""
    return getattr(settling, name), declared[name].unit


@dataclass(frozen=True)
class Timeline:
    """Instants of one recorded run, in s of simulated time (``None`` if they did not happen).

    Attributes
    ----------
    switch : float or None
        First step in a gain mode other than the first (cruise).
    passage : float or None
        First step at which the leader has passed every obstacle.
    clock_start : float or None
        Where the settling metric's clock starts (``switch`` or ``passage``).
    clock_reason : str
        ``"gain switch"`` or ``"leader passed the obstacle"``.
    settled : float or None
        ``clock_start + settling_time``: the instant the metric counts up to.
    end : float
        Last observed step.
    """

    switch: float | None
    passage: float | None
    clock_start: float | None
    clock_reason: str
    settled: float | None
    end: float


def timeline(trace, scenario, settling_time: float | None) -> Timeline:
    """The :class:`Timeline` of ``trace`` given the metric's ``settling_time`` (s or ``None``).

    The clock starts at the gain switch unless the settling metric declares
    ``trigger: obstacle-passed`` (``hold-band-settling``), or the gains never
    switch; both built-in settling metrics count up to ``clock_start +
    settling_time`` (the paper's rule only counts steps with the error above
    the tolerance, which on the paper's designs is every step from the switch).
    """
    import numpy as np

    switched = np.flatnonzero(trace.mode > 0)
    switch = float(trace.time[switched[0]]) if switched.size else None
    passage = leader_passage(trace, scenario.model.obstacles)
    trigger, _ = settling_parameter(scenario, "trigger")
    if trigger == "obstacle-passed" or switch is None:
        start, reason = passage, "leader passed the obstacle"
    else:
        start, reason = switch, "gain switch"
    settled = None
    if settling_time is not None and np.isfinite(settling_time) and start is not None:
        settled = start + float(settling_time)
    return Timeline(switch, passage, start, reason, settled, float(trace.time[-1]))


def obstacle_params(trace, index: int, obstacle) -> dict:
    """Obstacle ``index``'s tunables on every recorded step, (T,) each: the traced design's
    (``trace.params``, when the trace has them), else the scenario's."""
    import numpy as np

    steps = len(trace.time)
    params = getattr(trace, "params", None)
    table = {} if params is None else params.for_component(f"obstacles[{index}]")
    return obstacle.tunable_values({k: np.repeat(np.asarray(v)[:1], steps)
                                    for k, v in table.items()}, steps)


def obstacle_clearance(trace, index: int, obstacle):
    """Every agent's distance to the obstacle's surface on every recorded step, (T, A), m."""
    params = obstacle_params(trace, index, obstacle)
    distance, _ = obstacle.measure_trace(trace.positions, trace.time, params)
    return distance - obstacle.radius_of(params, len(trace.time))[:, None]


def obstacle_radius(trace, index: int, obstacle) -> float:
    """The obstacle's radius in the traced run (the design's, when it sets it), m."""
    if not len(trace.time):
        return float(obstacle.radius)
    return float(obstacle.radius_of(obstacle_params(trace, index, obstacle), len(trace.time))[0])


def obstacle_center(obstacle, t: float = 0.0):
    """The x-y centre (2,) of a round obstacle at ``t``: its ``center``, a moving one's
    ``center_at(t)``; ``None`` for a geometry without a centre."""
    import numpy as np

    moving = getattr(obstacle, "center_at", None)
    if callable(moving):
        return np.asarray(moving(t), dtype=float)[:2]
    center = getattr(obstacle, "center", None)
    return None if center is None else np.asarray(center[:2], dtype=float)


def leader_passage(trace, obstacles) -> float | None:
    """First recorded time at which the leader has passed every obstacle (latched per obstacle)."""
    import numpy as np

    if not obstacles:
        return None
    passed = np.ones(len(trace.time), dtype=bool)
    for index, obstacle in enumerate(obstacles):
        now = obstacle.passed_trace(trace.leader_position, trace.leader_velocity, trace.time,
                                    obstacle_params(trace, index, obstacle))
        passed &= np.maximum.accumulate(now.astype(bool))
    index = np.flatnonzero(passed)
    return float(trace.time[index[0]]) if index.size else None


def index_at(trace, t: float) -> int:
    """Index of the recorded step nearest to time ``t`` (clipped to the run)."""
    import numpy as np

    return int(np.clip(np.searchsorted(trace.time, t - 1e-9), 0, len(trace.time) - 1))


def draw_obstacles_2d(ax, obstacles, label: str | None = "obstacle", t: float = 0.0,
                      trace=None) -> None:
    """Filled circles for every round obstacle (x-y), moving ones where they are at ``t``
    (with their centre's path over ``trace``, dotted), of the radius of ``trace``'s design."""
    from matplotlib.patches import Circle

    for index, obstacle in enumerate(obstacles):
        center = obstacle_center(obstacle, t)
        if center is None:
            continue  # a geometry without a centre and radius has no circle to draw
        radius = obstacle.radius if trace is None else obstacle_radius(trace, index, obstacle)
        ax.add_patch(Circle(tuple(center), radius, facecolor="0.6", edgecolor="0.3",
                            alpha=0.6, label=label, zorder=1))
        if obstacle.moves and trace is not None and len(trace.time):
            times = trace.time[::max(1, len(trace.time) // 50)].tolist() + [trace.time[-1]]
            path = [obstacle_center(obstacle, float(at)) for at in times]
            ax.plot([c[0] for c in path], [c[1] for c in path], ":", color="0.3", linewidth=1.0,
                    zorder=1)
        label = None


def format_seconds(value: float | None) -> str:
    """``12.3 s`` (one decimal), ``-`` for none."""
    return "-" if value is None else f"{value:.1f} s"
