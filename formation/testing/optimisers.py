"""Optimiser plug-ins: a small budget on a small problem, run through the toolkit's driver.

An optimiser (group ``formation.optimisers``) is checked like any component
for its options (construction, YAML round trip, bad options refused), then
run by :func:`formation.optimiser.optimise`, exactly as ``formation
optimize`` runs it, on

- a *synthetic* problem (the default): a three-variable design vector of a
  tiny built-in scenario whose simulation is replaced by a smooth bowl with
  a failure region, so a run takes milliseconds; in penalty mode and in
  constraint mode (``objective.failure: constraint``);
- or a real scenario (``scenario=``, a path or a loaded Scenario; keep its
  horizon short), in the scenario's own objective mode.

On each run it checks that every ``evaluate`` batch is ``(B, n)`` or ``(n,)``,
finite and within the bounds; that no more than the budget is evaluated and
the whole budget is spent (the driver restarts a method that stops early);
that ``evaluate`` is not called again and again once it has raised
:class:`~formation.optimiser.BudgetExhausted`; that ``search`` returns ``None``
or an ``(n,)`` array; and that a second run with the same seed evaluates the
same designs in the same order, bit for bit.
"""

from __future__ import annotations

import numpy as np

from formation.studies.problem import Evaluation, Problem
from formation.testing.checker import Checker

BUDGET = 24
"""Evaluations per run of the check."""
RUNAWAY = 3
"""Calls of ``evaluate`` tolerated after the budget is spent before the run is stopped."""

SYNTHETIC = """\
name: conformance-optimiser
description: a tiny scenario whose simulation the optimiser check replaces by a formula
time: {dt: 0.1, horizon: 1.0}
agents:
  count: 2
  dim: 2
  initial: {frame: leader, positions: [[2.0, 0.0], [-2.0, 0.0]]}
dynamics: {kind: double-integrator}
leader: {kind: constant-velocity, start: [-50.0, -50.0], velocity: [5.0, 5.0]}
obstacles: [{kind: circle, center: [0.0, 0.0], radius: 20.0}]
controller:
  terms:
    repulsion: {kind: inverse-distance-repulsion}
    consensus: {kind: velocity-consensus}
  schedule: {kind: latched-distance-switch}
  gains:
    cruise: {repulsion: 0.5, consensus: 0.25}
    avoidance: {}
limits: {kind: norm-clip}
checks: [{kind: agent-separation, min_distance: 2.0}]
settling: {kind: paper-settling}
design:
  - {name: a, sets: controller.gains.avoidance.repulsion, lower: 0, upper: 10, initial: 2, fd_step: 0.01}
  - {name: b, sets: controller.gains.avoidance.consensus, scale: 0.1, lower: 0, upper: 100, initial: 70}
  - {name: c, sets: controller.schedule.switch_distance, lower: 20, upper: 120, initial: 40}
"""
"""The synthetic problem's scenario: 3 design variables with different scales and bounds."""


class _Stop(BaseException):
    """Stops an optimiser that broke the contract (not an Exception, so an optimiser's own
    ``except Exception`` cannot swallow it)."""


class CheckedProblem(Problem):
    """A problem that logs every batch an optimiser evaluates and what was wrong with it."""

    def __post_init__(self):
        super().__post_init__()
        self.log: list[np.ndarray] = []
        self.errors: list[str] = []
        self.after_budget = 0

    def evaluate(self, design):
        if self.remaining <= 0:
            self.after_budget += 1
            if self.after_budget > RUNAWAY:
                self.errors.append(f"search kept calling problem.evaluate after it raised "
                                   f"BudgetExhausted ({RUNAWAY} more calls); stop when the budget "
                                   "is spent (let BudgetExhausted propagate)")
                raise _Stop
        try:
            array = np.asarray(design, dtype=np.float64)
        except (TypeError, ValueError):
            array = None
        problem = self._inspect(design, array)
        if problem:
            self.errors.append(problem)
            raise _Stop
        self.log.append(np.atleast_2d(array).copy())
        return super().evaluate(design)

    def _inspect(self, given, array) -> str | None:
        """What is wrong with a batch given to ``evaluate``, or None."""
        n = self.n_var
        if array is None or not (array.shape == (n,) or (array.ndim == 2 and array.shape[1] == n
                                                         and len(array))):
            return (f"evaluate was called with {type(given).__name__} of shape {np.shape(given)}; "
                    f"the contract is a float array (B, n) = (B, {n}) or (n,) = ({n},)")
        rows = np.atleast_2d(array)
        if not np.all(np.isfinite(rows)):
            return f"evaluate was called with a non-finite design {rows.tolist()}"
        outside = (rows < self.lower) | (rows > self.upper)
        if np.any(outside):
            i, j = np.argwhere(outside)[0]
            return (f"evaluate was called with {self.names[j]} = {float(rows[i, j])!r} outside its "
                    f"bounds [{self.lower[j]:g}, {self.upper[j]:g}]; evaluate only points within "
                    "problem.lower and problem.upper")
        return None


class SyntheticProblem(CheckedProblem):
    """The synthetic problem: a smooth bowl, failing (agent collision) where ``c > 110``.

    The objective (``settling_time``, s) of effective values ``(a, b, c)`` is
    ``10 + (a - 6)^2 + 4 (b - 3)^2 + ((c - 60) / 20)^2``: its minimum, 10 s,
    lies inside the box at raw ``(6, 30, 60)``.
    """

    def _simulate(self, design):
        a, b, c = (design * self.scenario.design.scales).T
        settling = 10.0 + (a - 6.0) ** 2 + 4.0 * (b - 3.0) ** 2 + ((c - 60.0) / 20.0) ** 2
        collided = c > 110.0
        metrics = {m.result_name: np.zeros(len(design)) for m in self.scenario.model.all_metrics}
        metrics.update(settling_time=np.where(collided, np.nan, settling),
                       min_agent_distance=np.where(collided, 1.0, 2.0 + 0.01 * a),
                       min_obstacle_distance=np.full(len(design), 5.0))
        if self.constrained:  # columns: the collision check's margin, then "settled"
            objective = settling
            constraints = np.stack([(c - 110.0) / 10.0, np.where(collided, 1.0, -1.0)], axis=1)
        else:
            objective = np.where(collided, self.spec.penalty, settling)
            constraints = np.zeros((len(design), 0))
        failure = ["agent collision" if hit else None for hit in collided]
        return Evaluation(design.copy(), objective, constraints, ~collided, failure, ~collided,
                          metrics, np.zeros(len(design)))


def synthetic_problem(budget: int, constrained: bool = False) -> SyntheticProblem:
    """The synthetic problem with ``budget`` evaluations, in penalty or constraint mode."""
    from formation.scenario.loading import scenario_from_text

    text = SYNTHETIC + ("objective: {failure: constraint}\n" if constrained else "")
    return SyntheticProblem(scenario_from_text(text, "<conformance optimiser problem>"), budget=budget)


def real_problem(scenario, budget: int) -> CheckedProblem:
    """A checked problem of a real scenario (a path, bundled name or Scenario)."""
    from formation.scenario.loading import Scenario, load_scenario

    if not isinstance(scenario, Scenario):
        scenario = load_scenario(scenario)
    return CheckedProblem(scenario, budget=budget)


class OptimiserChecks(Checker):
    """Checks one optimiser class with one configuration of its options."""

    def __init__(self, cls, group, kwargs, rng, report, *, scenario=None, budget=BUDGET, seed=0):
        super().__init__(cls, group, kwargs, rng, report)
        self.scenario, self.budget, self.seed = scenario, budget, seed

    def run(self, dims=None):
        modes = [("scenario", None)] if self.scenario is not None else \
            [("penalty", False), ("constraint", True)]
        for label, constrained in modes:
            outer = self.where
            self.where = f"{outer}, {label} problem, budget {self.budget}, seed {self.seed}"
            try:
                self.check_optimisers(constrained)
            finally:
                self.where = outer

    def problem(self, constrained) -> CheckedProblem:
        if self.scenario is not None:
            return real_problem(self.scenario, self.budget)
        return synthetic_problem(self.budget, constrained)

    def check_optimisers(self, constrained):
        self.search_alone(self.problem(constrained))
        self.passed("search: batches (B, n) within bounds, stops at BudgetExhausted")
        first = self.optimise(self.problem(constrained))
        self.passed("optimise: budget respected and spent")
        again = self.optimise(self.problem(constrained))
        self.same_run(first, again)
        self.passed("optimise: the same seed evaluates the same designs")

    def search_alone(self, problem: CheckedProblem):
        """``search`` called directly on the problem, as one start of the driver sees it."""
        from formation.optimiser import BudgetExhausted

        optimiser = self.cls(**self.kwargs)
        rng = np.random.default_rng(self.seed)
        try:
            point = optimiser.search(problem, problem.x0.copy(), self.budget, rng)
        except BudgetExhausted:
            point = None
        except _Stop:
            point = None
        self.contract_kept(problem)
        self.returned_point(point, problem.n_var, "")

    def optimise(self, problem: CheckedProblem):
        """One run through the driver (:func:`formation.optimiser.optimise`), then its rules."""
        from formation.optimiser import optimise

        optimiser = self.cls(**self.kwargs)
        try:
            result = optimise(problem, optimiser, self.seed)
        except _Stop:
            result = None
        self.contract_kept(problem)
        self.budget_spent(problem)
        for i, point in enumerate(result.returned):
            self.returned_point(point, problem.n_var, f" (start {i} of the driver)")
        if result.best_design is None or np.asarray(result.best_design).shape != (problem.n_var,):
            raise self.fail(f"{self.name}: no best design of shape ({problem.n_var},) after the run")
        return problem, result

    def contract_kept(self, problem: CheckedProblem):
        if problem.errors:
            raise self.fail(f"{self.name}.search broke the contract: {problem.errors[0]}")

    def budget_spent(self, problem):
        if problem.evaluations > self.budget:
            raise self.fail(f"{self.name} made {problem.evaluations} evaluations on a budget of "
                            f"{self.budget}")
        if problem.evaluations < self.budget:
            raise self.fail(f"{self.name} stopped after {problem.evaluations} of {self.budget} "
                            "evaluations: a start that evaluates nothing ends the run; search must "
                            "evaluate at least one point per call")

    def returned_point(self, point, n, where):
        if point is None:
            return
        array = np.asarray(point)
        if array.shape != (n,) or not np.issubdtype(array.dtype, np.number) or \
                not np.all(np.isfinite(array)):
            raise self.fail(f"{self.name}.search returned {point!r}{where}; the contract is None or "
                            f"a finite array of shape (n,) = ({n},)")

    def same_run(self, first, again):
        (p1, r1), (p2, r2) = first, again
        a, b = np.concatenate(p1.log), np.concatenate(p2.log)
        if a.shape != b.shape or not np.array_equal(a, b):
            where = next((i for i in range(min(len(a), len(b))) if not np.array_equal(a[i], b[i])),
                         min(len(a), len(b)))
            raise self.fail(f"{self.name} is not deterministic for a seed: two runs with seed "
                            f"{self.seed} first differ at evaluation {where}; draw every random "
                            "number from the rng passed to search (and seed libraries from it)")
        if r1.best_objective != r2.best_objective:
            raise self.fail(f"{self.name}: two runs with seed {self.seed} found best objectives "
                            f"{r1.best_objective!r} and {r2.best_objective!r}")
