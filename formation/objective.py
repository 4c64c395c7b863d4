"""The scenario's ``objective`` section: what an optimiser minimises and how failures count.

Example::

    objective:
      metric: settling_time     # any metric's result name
      failure: penalty          # penalty (as the paper: a failed run scores `penalty`)
                                # or constraint (failures and margins become g(x) <= 0)
      penalty: 1.0e10
      cap: null                 # s: stop a candidate once its settling time reaches this
      constraints:              # extra margins, g = floor - metric (min) or metric - ceiling (max)
        - {metric: min_obstacle_distance, min: 3.0}
      objectives: [settling_time, min_obstacle_distance]   # for `formation pareto`

In penalty mode a run outside a constraint's bound scores the penalty too.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from .params import REQUIRED, Param
from .validate import Where

FIELDS = (
    Param("metric", "-", "result name of the metric to minimise (maximise if its sense is max)",
          "settling_time", kind="str"),
    Param("failure", "-", "penalty: a failed run scores `penalty`; constraint: failures and "
          "margins are constraints g(x) <= 0", "penalty", kind="str", choices=("penalty", "constraint")),
    Param("penalty", "-", "objective of a failed run (penalty mode)", 1e10),
    Param("cap", "s", "stop a candidate once its settling time reaches this (null: never)", None,
          lower=0.0, lower_open=True, optional=True),
)
BOUND_METRIC = Param("metric", "-", "result name of the constrained metric", REQUIRED, kind="str")
BOUND_MIN = Param("min", "-", "the metric must be at least this", None, optional=True)
BOUND_MAX = Param("max", "-", "the metric must be at most this", None, optional=True)


@dataclass(frozen=True)
class Bound:
    """A margin constraint on a metric: ``metric >= min`` and/or ``metric <= max``."""

    metric: str
    min: float | None = None
    max: float | None = None


@dataclass(frozen=True)
class ObjectiveSpec:
    """What to minimise and how failures count (see module docstring)."""

    metric: str = "settling_time"
    failure: str = "penalty"
    penalty: float = 1e10
    cap: float | None = None
    constraints: tuple[Bound, ...] = field(default_factory=tuple)
    objectives: tuple[str, ...] = ("settling_time", "min_obstacle_distance")


def parse_objective(w: Where, tree, metric_names) -> ObjectiveSpec:
    """Validate ``tree['objective']`` (absent: the defaults) against the scenario's metrics."""
    node = w.mapping(tree, "objective", "objective", required=False)
    if node is None:
        return ObjectiveSpec()
    w.keys(node, "objective", [p.name for p in FIELDS] + ["constraints", "objectives"])
    values = {p.name: w.field(node, p, "objective") for p in FIELDS}
    _known_metric(w, node, "metric", "objective.metric", values["metric"], metric_names)
    bounds = []
    for i, item, path in w.records(node, "constraints", "objective.constraints", ["metric", "min", "max"]):
        name = w.field(item, BOUND_METRIC, path)
        _known_metric(w, item, "metric", f"{path}.metric", name, metric_names)
        low, high = w.field(item, BOUND_MIN, path), w.field(item, BOUND_MAX, path)
        if low is None and high is None:
            raise w.error(node["constraints"], i, path, "expected min or max (or both)")
        bounds.append(Bound(name, low, high))
    names = w.sequence(node, "objectives", "objective.objectives", required=False)
    objectives = ObjectiveSpec.objectives
    if names is not None:
        for i, name in enumerate(names):
            _known_metric(w, names, i, f"objective.objectives[{i}]", name, metric_names)
        if len(set(names)) < 2:
            raise w.error(node, "objectives", "objective.objectives",
                          "expected at least two different metrics")
        objectives = tuple(names)
    return ObjectiveSpec(constraints=tuple(bounds), objectives=objectives, **values)


def _known_metric(w, node, key, path, name, metric_names) -> None:
    if name not in metric_names:
        from .registry import suggest

        raise w.error(node, key, path, f"unknown metric {name!r}{suggest(name, metric_names)}; "
                      f"this scenario computes: {', '.join(metric_names)}")
