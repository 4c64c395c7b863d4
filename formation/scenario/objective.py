"""The scenario's ``objective`` section: what an optimiser minimises and how failures count.

Example::

    objective:
      metric: settling_time     # any metric's result name (or an alias, formation.scenario.metric_names)
      failure: penalty          # penalty (as the paper: a failed run scores `penalty`)
                                # or constraint (failures and margins become g(x) <= 0)
      penalty: 1.0e10
      cap: null                 # s: stop a candidate once its settling time reaches this
      smooth: auto              # gradient methods minimise the interpolated settling time
                                # (off: the metric itself, with the design's fd_step)
      constraints:              # extra margins, g = floor - metric (min) or metric - ceiling (max)
        - {metric: min_obstacle_distance, min: 3.0}
      objectives: [settling_time, min_obstacle_distance]   # for `formation pareto`
      robust:                   # optional: a statistic over the uncertainty section's draws
        statistic: worst        # worst | mean | quantile:0.95 | cvar:0.1
        draws: 64               # null: the uncertainty section's
        seed: null
        max_failure_rate: 0.0   # share of draws that may fail
        race: true              # worst: skip a candidate's draws once it cannot be the best
        tie_break: mean         # orders designs of equal worst case (null: none)

In penalty mode a run outside a constraint's bound scores the penalty too.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from formation.params import REQUIRED, Param
from formation.scenario.robust_spec import RobustError, RobustSpec, parse_statistic, parse_tie_break
from formation.scenario.validation import Where

FIELDS = (
    Param("metric", "-", "result name of the metric to minimise (maximise if its sense is max)",
          "settling_time", kind="str"),
    Param("failure", "-", "penalty: a failed run scores `penalty`; constraint: failures and "
          "margins are constraints g(x) <= 0", "penalty", kind="str", choices=("penalty", "constraint")),
    Param("penalty", "-", "objective of a failed run (penalty mode)", 1e10),
    Param("cap", "s", "stop a candidate once its settling time reaches this (null: never)", None,
          lower=0.0, lower_open=True, optional=True),
    Param("smooth", "-", "auto: gradient-based optimisers minimise the paper's settling time "
          "with its band crossings interpolated (interpolated_settling_time); off: the metric "
          "itself, with the design's fd_step (the paper's MATLAB run)", "auto", kind="str",
          choices=("auto", "off")),
)
ROBUST_FIELDS = (
    Param("statistic", "-", "worst, mean, quantile:Q or cvar:A of the metric over the draws",
          "worst", kind="str"),
    Param("draws", "-", "number of draws (null: the uncertainty section's)", None, kind="int",
          lower=1, upper=1_000_000, optional=True),
    Param("seed", "-", "seed of the draws (null: the uncertainty section's)", None, kind="int",
          lower=0, upper=2**63 - 1, optional=True),
    Param("max_failure_rate", "-", "largest share of draws that may fail", 0.0, lower=0.0,
          upper=1.0),
    Param("race", "-", "worst: skip a candidate's remaining draws once it cannot be the best",
          True, kind="bool"),
    Param("tie_break", "-", "a second statistic (e.g. mean) that orders designs of equal "
          "statistic (null: none)", None, kind="str", optional=True),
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


def bound_labels(bounds, suffix: str = "") -> list[str]:
    """One label per constraint column of ``bounds``: ``metric >= min``, ``metric <= max``."""
    labels = []
    for bound in bounds:
        if bound.min is not None:
            labels.append(f"{bound.metric} >= {bound.min:g}{suffix}")
        if bound.max is not None:
            labels.append(f"{bound.metric} <= {bound.max:g}{suffix}")
    return labels


@dataclass(frozen=True)
class ObjectiveSpec:
    """What to minimise and how failures count (see module docstring)."""

    metric: str = "settling_time"
    failure: str = "penalty"
    penalty: float = 1e10
    cap: float | None = None
    smooth: str = "auto"
    constraints: tuple[Bound, ...] = field(default_factory=tuple)
    objectives: tuple[str, ...] = ("settling_time", "min_obstacle_distance")
    robust: RobustSpec | None = None

    def identity(self) -> dict:
        """What defines the problem, as plain data (a run directory's identity)."""
        return {"metric": self.metric, "failure": self.failure, "penalty": self.penalty,
                "cap": self.cap, "constraints": [[b.metric, b.min, b.max] for b in self.constraints],
                "robust": None if self.robust is None else self.robust.as_dict()}


def parse_objective(w: Where, tree, metric_names) -> ObjectiveSpec:
    """Validate ``tree['objective']`` (absent: the defaults) against the scenario's metrics."""
    node = w.mapping(tree, "objective", "objective", required=False)
    if node is None:
        return ObjectiveSpec()
    w.keys(node, "objective", [p.name for p in FIELDS] + ["constraints", "objectives", "robust"])
    values = {p.name: w.field(node, p, "objective") for p in FIELDS}
    values["metric"] = _known_metric(w, node, "metric", "objective.metric", values["metric"],
                                     metric_names)
    bounds = []
    for i, item, path in w.records(node, "constraints", "objective.constraints", ["metric", "min", "max"]):
        name = _known_metric(w, item, "metric", f"{path}.metric", w.field(item, BOUND_METRIC, path),
                             metric_names)
        low, high = w.field(item, BOUND_MIN, path), w.field(item, BOUND_MAX, path)
        if low is None and high is None:
            raise w.error(node["constraints"], i, path, "expected min or max (or both)")
        bounds.append(Bound(name, low, high))
    names = w.sequence(node, "objectives", "objective.objectives", required=False)
    objectives = ObjectiveSpec.objectives
    if names is not None:
        names = [_known_metric(w, names, i, f"objective.objectives[{i}]", name, metric_names)
                 for i, name in enumerate(names)]
        if len(set(names)) < 2:
            raise w.error(node, "objectives", "objective.objectives",
                          "expected at least two different metrics")
        objectives = tuple(names)
    return ObjectiveSpec(constraints=tuple(bounds), objectives=objectives,
                         robust=_robust(w, node), **values)


def _robust(w: Where, node) -> RobustSpec | None:
    section = w.mapping(node, "robust", "objective.robust", required=False)
    if section is None:
        return None
    path = "objective.robust"
    w.keys(section, path, [p.name for p in ROBUST_FIELDS])
    values = {p.name: w.field(section, p, path) for p in ROBUST_FIELDS}
    try:
        values["statistic"] = parse_statistic(values["statistic"], f"{path}.statistic")
    except RobustError as exc:
        raise w.error(section, "statistic", f"{path}.statistic",
                      str(exc).partition(": ")[2]) from None
    if values["tie_break"] is not None:
        try:
            values["tie_break"] = parse_tie_break(values["tie_break"], values["statistic"],
                                                  f"{path}.tie_break")
        except RobustError as exc:
            raise w.error(section, "tie_break", f"{path}.tie_break",
                          str(exc).partition(": ")[2]) from None
    return RobustSpec(**values)


def _known_metric(w, node, key, path, name, metric_names) -> str:
    """The result name of metric ``name`` (an alias allowed, :mod:`formation.scenario.metric_names`)."""
    from formation.scenario.metric_names import resolve, unknown

    metric = resolve(name, metric_names)
    if metric is None:
        raise w.error(node, key, path, unknown(name, metric_names))
    return metric
