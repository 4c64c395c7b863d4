"""One optimisation problem derived from a scenario, evaluated in batches.

The problem knows the design vector (names, bounds, scales, initial point)
and the scenario's objective section; every optimiser consumes it the same
way: ``evaluate(X)`` with ``X`` shaped ``(B, n)`` simulates the whole batch in
one call of the engine. The problem enforces the evaluation budget, records
every evaluation (design, objective, constraints, feasibility, failure
reason, wall time) and keeps the best point seen. It knows nothing of pymoo
or scipy: optimiser plug-ins adapt it.
"""

from __future__ import annotations

import dataclasses
import time
from dataclasses import dataclass, field

import numpy as np

from formation.api import simulate
from formation.scenario.objective import ObjectiveSpec, bound_labels
# the optimiser contract declares what a batch's results are and how a spent budget is signalled;
# the concrete problem answers with them (formation.studies.problem.BudgetExhausted / Evaluation, as before)
from formation.optimiser import BudgetExhausted, Evaluation
from formation.scenario.loading import Scenario

__all__ = ["BudgetExhausted", "Evaluation", "Best", "Problem"]


@dataclass
class Best:
    """The best evaluation so far: feasible first, then lowest objective."""

    design: np.ndarray | None = None
    objective: float = np.inf
    feasible: bool = False
    violation: float = np.inf
    evaluation: int = -1

    def offer(self, design, objective, feasible, violation, index) -> bool:
        better = (feasible and (not self.feasible or objective < self.objective)) or (
            not feasible and not self.feasible and (violation, objective) < (self.violation, self.objective))
        if better:
            self.design, self.objective, self.feasible = design.copy(), float(objective), bool(feasible)
            self.violation, self.evaluation = float(violation), index
        return better


@dataclass
class Problem:
    """The optimisation problem of a scenario (it implements
    :class:`formation.optimiser.ProblemProtocol`, all an optimiser sees).

    Parameters
    ----------
    scenario : Scenario
    budget : int or None
        Largest number of evaluations; ``None`` for no limit.
    spec : ObjectiveSpec, optional
        Defaults to ``scenario.objective``.
    listeners : list of callable
        Called as ``listener(problem, evaluation, first_index)`` after each batch
        (recording to disk, progress bars).
    cache : dict, optional
        Evaluations already made (``tuple(x) -> row`` from a previous run):
        returned without simulating, so an interrupted deterministic run
        resumes where it stopped. They count towards the budget.
    executor : Executor, optional
        Where batches run (:mod:`formation.execution.executors`; default: this process).
    prefilter : object, optional
        Anything with ``unstable(X) -> (B,) bool`` and ``reason`` (for example
        :class:`formation.analysis.prefilter.StabilityPrefilter`): designs it
        rejects are not simulated; they count as evaluations that failed
        with its ``reason``, and ``rejected`` counts them.
    """

    scenario: Scenario
    budget: int | None = None
    spec: ObjectiveSpec | None = None
    listeners: list = field(default_factory=list)
    cache: dict = field(default_factory=dict)
    prefilter: object = None
    executor: object = None

    def __post_init__(self):
        if self.spec is None:
            self.spec = self.scenario.objective
        if self.spec.cap is not None:  # a censored copy: the caller's scenario is left as it was
            self.scenario = self.scenario.with_model(
                dataclasses.replace(self.scenario.model, settling_cap=self.spec.cap))
        model = self.scenario.model
        self._sense = {m.result_name: m.sense for m in model.all_metrics}
        self.evaluations = 0
        self.rejected = 0    # designs the prefilter kept from simulation
        self.best = Best()
        self.history: list[float] = []   # best objective after each evaluation
        self.robust = None
        if self.spec.robust is not None:
            from formation.robust.objective import RobustEvaluator

            self.robust = RobustEvaluator(self.scenario, self.spec, self.executor)

    # -- the design space ----------------------------------------------------
    @property
    def n_var(self) -> int:
        return len(self.scenario.design)

    @property
    def names(self) -> list[str]:
        return self.scenario.design.names

    @property
    def lower(self) -> np.ndarray:
        return self.scenario.design.lower

    @property
    def upper(self) -> np.ndarray:
        return self.scenario.design.upper

    @property
    def x0(self) -> np.ndarray:
        return self.scenario.design.initial

    @property
    def fd_steps(self) -> np.ndarray:
        """Relative forward-difference step per variable (``nan`` where the design gives none)."""
        return self.scenario.design.fd_steps

    @property
    def constrained(self) -> bool:
        return self.spec.failure == "constraint"

    @property
    def metric_names(self) -> list[str]:
        """Keys of ``Evaluation.metrics``: every metric (over the draws, for a robust problem)."""
        if self.robust is not None:
            return self.robust.metric_names
        return [m.result_name for m in self.scenario.model.all_metrics]

    @property
    def constraint_names(self) -> list[str]:
        """One name per column of ``Evaluation.constraints`` (empty in penalty mode)."""
        if self.robust is not None:
            return self.robust.constraint_names
        if not self.constrained:
            return []
        names = [f"{c.reason} margin" if c.margin is not None else c.reason
                 for c in self.scenario.model.checks]
        names.append("settled")
        return names + bound_labels(self.spec.constraints)

    @property
    def remaining(self) -> float:
        return np.inf if self.budget is None else self.budget - self.evaluations

    # -- evaluation ------------------------------------------------------------
    def evaluate(self, design) -> Evaluation:
        """Evaluate a batch ``(B, n)`` (or one ``(n,)`` vector) in one engine call.

        When the budget cannot hold the whole batch, the rows that fit are
        evaluated and recorded, then :class:`BudgetExhausted` is raised.
        """
        design = np.atleast_2d(np.asarray(design, dtype=np.float64))
        if self.remaining <= 0:
            raise BudgetExhausted
        fits = int(min(len(design), self.remaining))
        result = self._evaluate_rows(design[:fits])
        first = self.evaluations
        self.evaluations += len(result)
        for i in range(len(result)):
            violation = float(np.sum(np.maximum(result.constraints[i], 0.0)))
            self.best.offer(result.design[i], result.objective[i], result.feasible[i], violation, first + i)
            self.history.append(self.best.objective)
        for listener in self.listeners:
            listener(self, result, first)
        if fits < len(design):
            raise BudgetExhausted
        return result

    def _evaluate_rows(self, design: np.ndarray) -> Evaluation:
        keys = [tuple(row) for row in design]
        fresh = [i for i, k in enumerate(keys) if k not in self.cache]
        parts = {}
        if fresh and self.prefilter is not None:
            rejected = self.prefilter.unstable(design[fresh])
            for i in np.asarray(fresh)[rejected]:
                parts[int(i)] = self._rejected(design[int(i)])
            self.rejected += int(np.sum(rejected))
            fresh = [i for i, r in zip(fresh, rejected) if not r]
        if fresh:
            computed = self._simulate(design[fresh])
            for j, i in enumerate(fresh):
                parts[i] = computed.take([j])
        for i, k in enumerate(keys):
            if i not in parts:
                parts[i] = self.cache[k]
        return _concat([parts[i] for i in range(len(design))])

    def _simulate(self, design: np.ndarray) -> Evaluation:
        if self.robust is not None:
            incumbent = self.best.objective if self.best.feasible else None
            return self.robust.evaluate(design, incumbent)
        start = time.perf_counter()
        result = simulate(self.scenario, design, executor=self.executor)
        elapsed = time.perf_counter() - start
        metrics = dict(result.metrics)
        bounds = self._bound_columns(result)
        within = np.all(bounds <= 0.0, axis=1)
        objective = self._objective(result, within)
        constraints = self._constraints(result, bounds)
        feasible = result.feasible & within & np.all(constraints <= 0.0, axis=1)
        return Evaluation(result.design, objective, constraints, feasible, list(result.failure),
                          result.settled, metrics, np.full(len(design), elapsed / len(design)))

    def _rejected(self, x: np.ndarray) -> Evaluation:
        """The record of a design the prefilter rejected: failed, every constraint violated."""
        names = self.metric_names
        width = len(self.constraint_names)
        return Evaluation(x[None, :].copy(), np.array([self.spec.penalty]), np.ones((1, width)),
                          np.array([False]), [self.prefilter.reason], np.array([False]),
                          {name: np.array([np.nan]) for name in names}, np.zeros(1))

    def _objective(self, result, within: np.ndarray) -> np.ndarray:
        spec = self.spec
        name = spec.metric
        values = result.metrics[name].astype(np.float64)
        if name == self.scenario.model.settling.result_name:
            values = np.where(result.settled, values, result.partial)
        if self._sense.get(name) == "max":
            values = -values
        if not self.constrained:  # a failure, or a metric outside its bound, scores the penalty
            values = np.where(result.feasible & within, values, spec.penalty)
        return values

    def _bound_columns(self, result) -> np.ndarray:
        """``g <= 0`` for each metric bound of the objective section, (B, m)."""
        columns = []
        for bound in self.spec.constraints:
            values = np.nan_to_num(result.metrics[bound.metric], nan=-np.inf)
            if bound.min is not None:
                columns.append(np.nan_to_num(bound.min - values, posinf=1e10))
            if bound.max is not None:
                columns.append(np.nan_to_num(values - bound.max, neginf=-1e10, posinf=1e10))
        return np.stack(columns, axis=1) if columns else np.zeros((len(result), 0))

    def _constraints(self, result, bounds: np.ndarray) -> np.ndarray:
        if not self.constrained:
            return np.zeros((len(result), 0))
        columns = []
        for check in self.scenario.model.checks:
            margin = check.margin(result.metrics)
            fired = np.array([f == check.reason for f in result.failure])
            if margin is None:
                margin = np.where(fired, 1.0, -1.0)
            else:  # a run this check failed violates it, whatever the margin says
                margin = np.where(fired, np.maximum(margin, 1e-9), margin)
            columns.append(np.nan_to_num(margin, nan=1.0, posinf=1.0, neginf=-1.0))
        columns.append(np.where(result.settled, -1.0, 1.0))
        return np.concatenate([np.stack(columns, axis=1), bounds], axis=1)

    def merit(self, evaluation: Evaluation) -> np.ndarray:
        """One number per row for optimisers that cannot see constraints.

        Feasible rows keep their objective; infeasible rows score the penalty
        plus their total violation, so a less violating point still ranks
        better.
        """
        if not self.constrained:
            return evaluation.objective
        violation = np.sum(np.maximum(evaluation.constraints, 0.0), axis=1)
        return np.where(evaluation.feasible, evaluation.objective, self.spec.penalty + violation)


def _concat(parts: list[Evaluation]) -> Evaluation:
    metrics = {k: np.concatenate([p.metrics[k] for p in parts]) for k in parts[0].metrics}
    return Evaluation(np.concatenate([p.design for p in parts]),
                      np.concatenate([p.objective for p in parts]),
                      np.concatenate([p.constraints for p in parts]),
                      np.concatenate([p.feasible for p in parts]),
                      [f for p in parts for f in p.failure],
                      np.concatenate([p.settled for p in parts]), metrics,
                      np.concatenate([p.wall_time for p in parts]))
