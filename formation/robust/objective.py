"""The robust objective of a :class:`~formation.studies.problem.Problem`: a statistic over draws.

Every candidate of a batch is simulated on the same draws (common random
numbers), all candidates x draws of a stage in one call of the executor. A
draw fails when a check fires, the run never settles, or a metric leaves a
bound of the objective section. With at most ``max_failure_rate`` of the
draws failed, the objective is the statistic of the metric over the draws
that did not fail; beyond it the candidate scores the penalty (penalty mode)
or violates ``failure rate <= max`` (constraint mode, where each check's and
bound's margin over the draws is a constraint too).

A ``tie_break`` statistic (for example the mean) orders designs whose
statistic is equal: the objective moves by less than ``TIE_WEIGHT`` towards
the better tie-break (:func:`~formation.scenario.robust_spec.tie_broken`). Worst settling
times are whole steps, so without it many designs tie and an optimiser
drifts on their plateau.

Racing (``worst`` statistic, ``race: true``): draws are simulated in stages
of 8, 8, 16, 32, ... A candidate that has failed too often, or whose worst
draw so far already reaches the best feasible objective found (the
incumbent), cannot become the best: its remaining draws are skipped, and
every run stops once its settling time reaches the incumbent's. Its
recorded figures are then bounds (the true worst is at least that), which is
all an optimiser needs to rank it below the incumbent. With a tie-break the
cut is ``worst - TIE_WEIGHT >= incumbent``, and runs stop at the incumbent
plus ``TIE_WEIGHT``, so a candidate that ties the incumbent's worst case is
simulated on every draw.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np

from formation.robust.draws import DrawSet, tighter_cap
from formation.scenario.objective import bound_labels
from formation.optimiser import Evaluation
from formation.scenario.robust_spec import NEVER_SETTLED, TIE_WEIGHT, Statistic, tie_broken
from formation.robust.evaluation import check_robust, draw_failures

EXTRA_METRICS = ("mean", "median", "p95", "worst")
FIRST_STAGE = 8


class RobustEvaluator:
    """Evaluates batches of designs over the draws of ``scenario``.

    Parameters
    ----------
    scenario : Scenario
        Its ``model.settling_cap`` (the objective's cap) applies to every draw.
    spec : ObjectiveSpec
        With ``robust`` set.
    executor : Executor, optional
    draw_values : list of dict, optional
        The draws to use instead of the spec's (a validation pool).
    """

    def __init__(self, scenario, spec, executor=None, draw_values=None):
        check_robust(scenario)
        self.spec = spec
        self.robust = spec.robust
        self.executor = executor
        uncertainty = scenario.uncertainty
        if draw_values is None:
            draw_values = uncertainty.sample(self.robust.draws, self.robust.seed) + \
                [dict(d) for d in self.robust.extra_draws]
        self.draw_values = [dict(d) for d in draw_values]
        self.seed = uncertainty.seed_of(self.robust.seed)
        self.draws = DrawSet(scenario, self.draw_values)
        self.count = len(self.draws)
        self.allowed = int(math.floor(self.robust.max_failure_rate * self.count + 1e-9))
        model = scenario.model
        self.checks = model.checks
        self.settling = model.settling.result_name
        self.senses = {m.result_name: m.sense for m in model.all_metrics}
        self.base_names = [m.result_name for m in model.all_metrics]
        self.racing = self.robust.race and self.robust.statistic.kind == "worst"
        # how far below its worst case a tie-break can move a candidate's objective
        self.tie_slack = TIE_WEIGHT if self.robust.tie_break is not None else 0.0
        self.simulated = 0       # runs simulated
        self.skipped = 0         # runs racing made unnecessary
        self.simulated_steps = 0

    # -- what the records hold ---------------------------------------------------
    @property
    def metric_names(self) -> list[str]:
        objective = self.spec.metric
        return [*self.base_names, *[f"{objective}_{s}" for s in EXTRA_METRICS],
                "failure_rate", "draws_simulated"]

    @property
    def constraint_names(self) -> list[str]:
        if self.spec.failure != "constraint":
            return []
        names = [f"failure rate <= {self.robust.max_failure_rate:g}"]
        names += [f"{c.reason} (worst admissible draw)" for c in self.checks]
        return names + bound_labels(self.spec.constraints, " (worst admissible draw)")

    # -- evaluation ----------------------------------------------------------------
    def evaluate(self, design: np.ndarray, incumbent: float | None = None) -> Evaluation:
        """Evaluate ``design`` (C, n); ``incumbent`` is the best feasible objective so far."""
        start = time.perf_counter()
        design = np.atleast_2d(design)
        candidates = len(design)
        cap = incumbent + self.tie_slack if self.racing and incumbent is not None \
            and np.isfinite(incumbent) and self.spec.metric == self.settling else None
        shape = (candidates, self.count)
        metrics = {n: np.full(shape, np.nan) for n in self.base_names}
        failure = np.full(shape, None, dtype=object)
        partial = np.full(shape, np.nan)
        done = np.zeros(shape, dtype=bool)
        active = np.ones(candidates, dtype=bool)
        for lo, hi in self._stages():
            rows = np.flatnonzero(active)
            if len(rows) == 0:
                break
            columns = np.arange(lo, hi)
            outcome = self.draws.run(design[rows], columns, self.executor, cap)
            block = np.ix_(rows, columns)
            for name in self.base_names:
                metrics[name][block] = outcome.metrics[name]
            failure[block] = draw_failures(outcome, tighter_cap(self.draws.cap, cap))
            partial[block] = outcome.partial
            done[block] = True
            self.simulated += len(rows) * len(columns)
            self.simulated_steps += int(outcome.steps.sum())
            if self.racing:
                active &= ~self._hopeless(metrics, failure, partial, done, incumbent)
        self.skipped += int(np.sum(~done))
        return self._evaluation(design, metrics, failure, partial, done,
                                time.perf_counter() - start)

    def inspect(self, design: np.ndarray) -> "DrawCheck":
        """One design (n,) on every draw, without racing: which draws fail, and how badly."""
        design = np.atleast_2d(np.asarray(design, dtype=np.float64))[:1]
        outcome = self.draws.run(design, None, self.executor)
        failure = draw_failures(outcome, self.draws.cap)
        failed = self._failed(outcome.metrics, failure)[0]
        values = self._values(outcome.metrics, outcome.partial, failed)[0]
        self.simulated += self.count
        return DrawCheck(failed, values, self._severity(outcome.metrics, failure)[0])

    def _severity(self, metrics, failure) -> np.ndarray:
        """How far each run (C, K) is past its worst check or bound (0 when none says)."""
        flat = {name: values.reshape(-1) for name, values in metrics.items()}
        shape = failure.shape
        worst = np.zeros(shape)
        for check in self.checks:
            margin = check.margin(flat)
            if margin is not None:
                margin = np.nan_to_num(np.asarray(margin, dtype=np.float64).reshape(shape), nan=0.0)
                worst = np.maximum(worst, np.where(failure == check.reason, margin, 0.0))
        for bound in self.spec.constraints:
            values = np.nan_to_num(metrics[bound.metric], nan=0.0)
            if bound.min is not None:
                worst = np.maximum(worst, bound.min - values)
            if bound.max is not None:
                worst = np.maximum(worst, values - bound.max)
        return worst

    def _stages(self):
        if not self.racing:
            yield 0, self.count
            return
        lo, size = 0, FIRST_STAGE
        while lo < self.count:
            hi = min(self.count, lo + size)
            yield lo, hi
            size = max(size, hi)     # 8, 8, 16, 32, ...: each stage doubles the draws seen
            lo = hi

    def _hopeless(self, metrics, failure, partial, done, incumbent) -> np.ndarray:
        failed = self._failed(metrics, failure)
        too_many = np.sum(failed & done, axis=1) > self.allowed
        if incumbent is None or not np.isfinite(incumbent):
            return too_many
        values = self._values(metrics, partial, failed | ~done)
        worst = Statistic("worst").reduce(values, self.senses.get(self.spec.metric, "min"))
        sign = -1.0 if self.senses.get(self.spec.metric) == "max" else 1.0
        return too_many | (sign * worst - self.tie_slack >= incumbent)

    def _failed(self, metrics, failure) -> np.ndarray:
        """Draws that failed: a check fired, never settled, or outside a metric bound (C, K)."""
        failed = failure != None  # noqa: E711 (elementwise on objects)
        for bound in self.spec.constraints:
            values = metrics[bound.metric]
            if bound.min is not None:
                failed |= values < bound.min
            if bound.max is not None:
                failed |= values > bound.max
        return failed

    def _values(self, metrics, partial, excluded) -> np.ndarray:
        """The objective metric per draw, censored settling times included, ``nan`` where excluded."""
        values = metrics[self.spec.metric]
        if self.spec.metric == self.settling:
            values = np.where(np.isnan(values), partial, values)
        return np.where(excluded, np.nan, values)

    def _evaluation(self, design, metrics, failure, partial, done, elapsed) -> Evaluation:
        spec, robust = self.spec, self.robust
        failed = self._failed(metrics, failure) & done
        simulated = np.sum(done, axis=1)
        failures = np.sum(failed, axis=1)
        rate = failures / np.maximum(simulated, 1)
        sense = self.senses.get(spec.metric, "min")
        admitted = self._values(metrics, partial, failed | ~done)
        objective = robust.statistic.reduce(admitted, sense)
        all_failed = np.isnan(objective)
        fallback = robust.statistic.reduce(self._values(metrics, partial, ~done), sense)
        if sense == "max":
            objective, fallback = -objective, -fallback
        if robust.tie_break is not None:
            sign = -1.0 if sense == "max" else 1.0
            objective = tie_broken(objective, sign * robust.tie_break.reduce(admitted, sense))
        admissible = failures <= self.allowed
        if spec.failure == "constraint":
            constraints = self._constraints(metrics, failure, failed, done, rate)
            objective = np.where(all_failed, fallback, objective)
            feasible = admissible & ~all_failed & np.all(constraints <= 0.0, axis=1)
        else:
            constraints = np.zeros((len(design), 0))
            feasible = admissible & ~all_failed
            objective = np.where(feasible, objective, spec.penalty)
        objective = np.nan_to_num(objective, nan=spec.penalty)
        summary = self._metrics(metrics, failed, done, rate, simulated)
        reasons = [_failure_text(failure[c][done[c]], failed[c][done[c]], feasible[c])
                   for c in range(len(design))]
        never = np.any((failure == NEVER_SETTLED) & done, axis=1)
        return Evaluation(design.copy(), objective, constraints, feasible, reasons, ~never,
                          summary, np.full(len(design), elapsed / len(design)))

    def _metrics(self, metrics, failed, done, rate, simulated) -> dict:
        statistic = self.robust.statistic
        excluded = failed | ~done
        out = {name: statistic.reduce(np.where(excluded, np.nan, metrics[name]),
                                      self.senses.get(name, "min"))
               for name in self.base_names}
        values = np.where(excluded, np.nan, metrics[self.spec.metric])
        sense = self.senses.get(self.spec.metric, "min")
        for label, stat in zip(EXTRA_METRICS, (Statistic("mean"), Statistic("quantile", 0.5),
                                               Statistic("quantile", 0.95), Statistic("worst"))):
            out[f"{self.spec.metric}_{label}"] = stat.reduce(values, sense)
        out["failure_rate"] = rate.astype(np.float64)
        out["draws_simulated"] = simulated.astype(np.float64)
        return out

    def _constraints(self, metrics, failure, failed, done, rate) -> np.ndarray:
        columns = [rate - self.robust.max_failure_rate]
        flat = {name: values.reshape(-1) for name, values in metrics.items()}
        shape = failed.shape
        for check in self.checks:
            fired = failure == check.reason
            margin = check.margin(flat)
            if margin is None:
                margin = np.where(fired, 1.0, -1.0)
            else:  # a run this check failed violates it, whatever the margin says
                margin = np.asarray(margin, dtype=np.float64).reshape(shape)
                margin = np.where(fired, np.maximum(margin, 1e-9), margin)
            columns.append(self._admissible_worst(np.nan_to_num(margin, nan=1.0), done))
        for bound in self.spec.constraints:
            values = metrics[bound.metric]
            if bound.min is not None:
                columns.append(self._admissible_worst(np.nan_to_num(bound.min - values, nan=1e10), done))
            if bound.max is not None:
                columns.append(self._admissible_worst(np.nan_to_num(values - bound.max, nan=1e10), done))
        return np.stack(columns, axis=1)

    def _admissible_worst(self, margin, done) -> np.ndarray:
        """Per row, the largest margin once the ``allowed`` worst draws are set aside."""
        margin = np.where(done, margin, -np.inf)
        ordered = np.sort(margin, axis=1)[:, ::-1]
        index = min(self.allowed, ordered.shape[1] - 1)
        return np.maximum(ordered[:, index], -1e10)


@dataclass
class DrawCheck:
    """One design on each of K draws (:meth:`RobustEvaluator.inspect`), arrays (K,).

    Attributes
    ----------
    failed : ndarray of bool
        A check fired, the run never settled, or a metric left a bound.
    values : ndarray
        The objective metric of each draw that did not fail (``nan`` where it did).
    severity : ndarray
        How far past its check's or bound's limit each draw is (0 without a margin).
    """

    failed: np.ndarray
    values: np.ndarray
    severity: np.ndarray

    @property
    def failures(self) -> int:
        return int(np.sum(self.failed))

    def worst(self, sense: str = "min") -> float | None:
        value = Statistic("worst").reduce(self.values[None], sense)[0]
        return None if np.isnan(value) else float(value)

    def hardest_failures(self, count: int) -> list[int]:
        """Up to ``count`` failed draws, the furthest past their limit first."""
        failed = np.flatnonzero(self.failed)
        order = np.lexsort((failed, -self.severity[failed]))
        return [int(k) for k in failed[order][:count]]


def _failure_text(failure, failed, feasible) -> str | None:
    """``None`` for an admissible candidate, else ``3/64 draws failed (obstacle hit 2, ...)``."""
    if feasible:
        return None
    count = int(np.sum(failed))
    if count == 0:
        return "constraint violated"
    reasons: dict[str, int] = {}
    for reason, bad in zip(failure, failed):
        if bad:
            key = reason or "outside a metric bound"
            reasons[key] = reasons.get(key, 0) + 1
    detail = ", ".join(f"{k} {v}" for k, v in reasons.items())
    return f"{count}/{len(failure)} draws failed ({detail})"
