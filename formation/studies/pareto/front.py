"""Multi-objective studies: the trade-off between settling time and clearance.

The objectives are metrics of the scenario (``settling_time``,
``min_obstacle_distance``, ``min_agent_distance``, ``control_effort``, ...),
each minimised or maximised according to its metric's ``sense``. Failures
(collision, obstacle hit, never settled) and user floors are constraints
``G <= 0`` that the algorithm handles, never penalty values that distort the
front. pymoo's NSGA-II runs two objectives, NSGA-III three or more; a
generation is one batched evaluation. Before it, the start designs
(references, earlier runs) and one single-objective search per objective
give the front its ends (:mod:`formation.studies.pareto.extremes`); every
evaluation of these phases is part of the study. The front reported is the
non-dominated set of every feasible point evaluated, not only of the last
population. :mod:`formation.studies.pareto.seeds` runs a study over several seeds.
"""

from __future__ import annotations

import dataclasses
from contextlib import contextmanager
from dataclasses import dataclass

import numpy as np

from formation.errors import ParetoError
from formation.scenario.metric_names import ALIASES  # noqa: F401 - the aliases' one home; kept importable from here
from formation.studies.pareto.extremes import ExtremeSearch
from formation.studies.pareto.refine import Refinement
from formation.studies.pareto.dominance import as_minimised, default_reference_point, hypervolume, knee_point, non_dominated
from formation.studies.problem import BudgetExhausted, Evaluation, Problem

def resolve_metric(scenario, name: str, option: str = "--objectives") -> str:
    """The result name of metric ``name`` (an alias allowed, :mod:`formation.scenario.metric_names`)."""
    from formation.scenario.metric_names import resolve_metric as resolve

    return resolve(scenario, name, option, ParetoError)


def resolve_objectives(scenario, names) -> list[str]:
    """Metric result names for ``names`` (aliases allowed); at least two, all computed."""
    resolved = [resolve_metric(scenario, name) for name in names]
    if len(set(resolved)) < 2:
        raise ParetoError("--objectives: expected at least two different metrics, e.g. "
                          "settling_time,obstacle_clearance")
    return resolved


@dataclass
class Front:
    """The non-dominated feasible set found by a study.

    Attributes
    ----------
    objectives : list of str
        Metric names, in column order.
    senses : list of str
        ``"min"`` or ``"max"`` per objective.
    design : ndarray, shape (P, n)
    values : ndarray, shape (P, k)
        Each objective in its own sense (clearance positive, in m).
    evaluation : ndarray of int, shape (P,)
        Index of each point in the study's evaluation record.
    knee : int
        Row of the knee point (largest distance from the line, or plane,
        through the extreme points in normalised objective space).
    hypervolume : list of float
        Hypervolume of the feasible non-dominated set after each generation,
        against one reference point for the whole run.
    reference_point : ndarray, shape (k,)
        In minimisation form.
    evaluations : int
    checkpoints : list of int
        Evaluations done at each entry of ``hypervolume`` (after the start
        designs, each extreme search and each generation).
    """

    objectives: list
    senses: list
    design: np.ndarray
    values: np.ndarray
    evaluation: np.ndarray
    knee: int
    hypervolume: list
    reference_point: np.ndarray
    evaluations: int
    checkpoints: list = dataclasses.field(default_factory=list)

    def minimised(self) -> np.ndarray:
        return as_minimised(self.values, self.senses)

    def reference_in_own_sense(self) -> np.ndarray:
        return as_minimised(self.reference_point, self.senses)








def objective_values(evaluation: Evaluation, objectives, settling: str) -> np.ndarray:
    """Each objective in its own sense, shape (B, k).

    The settling time is the problem's objective column (see
    :func:`pareto_spec`): a censored or unsettled run counts with the time
    it was stopped at, and a robust one with the statistic over every draw.
    """
    columns = [evaluation.objective if name == settling else evaluation.metrics[name]
               for name in objectives]
    return np.nan_to_num(np.stack(columns, axis=1).astype(np.float64), nan=1e10, posinf=1e10, neginf=-1e10)


class StudyRecord:
    """Every batch a study evaluated, in evaluation order (a problem listener).

    Attributes
    ----------
    batches : list of Evaluation
    counts : list of int
        Evaluations done at each point the hypervolume is recorded (after the
        start designs, each extreme search and each generation).
    """

    def __init__(self, objectives, senses, settling: str):
        self.objectives, self.senses, self.settling = list(objectives), list(senses), settling
        self.batches: list[Evaluation] = []
        self.counts: list[int] = []

    def __call__(self, problem, evaluation, first) -> None:
        self.batches.append(evaluation)

    def mark(self) -> None:
        count = sum(len(b) for b in self.batches)
        if not self.counts or self.counts[-1] != count:
            self.counts.append(count)

    def values(self, evaluation: Evaluation) -> np.ndarray:
        return objective_values(evaluation, self.objectives, self.settling)

    def minimised(self, evaluation: Evaluation) -> np.ndarray:
        return as_minimised(self.values(evaluation), self.senses)

    def stacked(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Design (N, n), minimised objectives (N, k), feasible (N,), constraints (N, m) of every point."""
        if not self.batches:
            return np.zeros((0, 0)), np.zeros((0, len(self.objectives))), np.zeros(0, bool), np.zeros((0, 0))
        return (np.concatenate([b.design for b in self.batches]),
                np.concatenate([self.minimised(b) for b in self.batches]),
                np.concatenate([b.feasible for b in self.batches]),
                np.concatenate([b.constraints for b in self.batches]))

    def feasible_minimised(self) -> np.ndarray:
        """Every feasible point evaluated, minimisation form, shape (N, k)."""
        rows = [self.minimised(b)[b.feasible] for b in self.batches]
        return np.concatenate(rows) if rows else np.zeros((0, len(self.objectives)))


def pareto_spec(scenario, spec=None, floors=()):
    """The objective section a study uses: failures as constraints, ``floors`` added, no racing.

    Its metric is the settling time, so that the objective column of every
    evaluation is the settling time as an optimiser sees it (censored runs
    at their stopping time, robust ones as the statistic over the draws).
    """
    spec = scenario.objective if spec is None else spec
    robust = None if spec.robust is None else dataclasses.replace(spec.robust, race=False)
    return dataclasses.replace(spec, metric=scenario.model.settling.result_name, failure="constraint",
                               robust=robust, constraints=tuple(spec.constraints) + tuple(floors))


def run_pareto(scenario, objectives, budget: int, seed: int, pop_size: int = 100,
               floors=(), listeners=(), *, spec=None, executor=None, initial=None,
               extremes: ExtremeSearch = ExtremeSearch(), log_objectives=None,
               reference_point=None, record_to=None, prefilter: str = "none",
               refinement: Refinement = Refinement()) -> tuple[Front, Problem, StudyRecord]:
    """Find the non-dominated feasible designs of ``scenario`` for ``objectives``.

    The start designs (the scenario's initial point and references, and
    ``initial``) are evaluated first, then each objective's extreme is
    searched (:mod:`formation.studies.pareto.extremes`), then NSGA-II (two
    objectives) or NSGA-III (three or more) starts from the non-dominated
    designs found so far, and the last part of the budget refines the front
    with local steps from its designs (:mod:`formation.studies.pareto.refine`).

    Parameters
    ----------
    scenario : Scenario
    objectives : list of str
        Metric result names (see :func:`resolve_objectives`).
    budget, seed, pop_size : int
    floors : sequence of Bound
        Extra constraints (``min_obstacle_distance >= 3``).
    listeners : sequence of callable
        Problem listeners (progress, recording).
    spec : ObjectiveSpec, optional
        Default: the scenario's objective section. A robust spec makes every
        objective a statistic over the draws (racing off); failures are
        always constraints.
    executor : Executor, optional
        Where batches run; results do not depend on it.
    initial : array_like, shape (M, n), optional
        More start designs (the best designs of earlier runs).
    extremes : ExtremeSearch
        The single-objective searches for the front's ends.
    log_objectives : sequence of str, optional
        Objectives the multi-objective algorithm sees as their logarithm (the
        front is the same set; only the crowding distance changes). Default:
        :func:`default_logged`.
    reference_point : array_like, shape (k,), optional
        Of the hypervolume, each objective in its own sense (default: just
        worse than every feasible point evaluated).
    record_to : RunDirectory, optional
        Every evaluation is appended to its ``evaluations.csv``; those
        already there (an interrupted run of the same study) are replayed.
    prefilter : {"none", "stability"}
        ``stability``: designs whose linearisation is unstable count as failed
        evaluations without being simulated (:func:`formation.studies.optimisation_run.make_prefilter`).
    refinement : Refinement
        The part of the budget spent last on local steps from the front
        (``Refinement(share=0)``: none, NSGA spends the rest).

    Returns
    -------
    Front, Problem, StudyRecord
        The front, the problem (its evaluation count) and every batch evaluated.
    """
    from formation.studies.pareto.extremes import reference_designs, search_extremes
    from formation.studies.pareto.refine import check_shares, refine_front
    from formation.studies.optimisation_run import make_prefilter

    if extremes.enabled:
        check_shares(refinement, extremes.shares(len(objectives)))

    senses = [next(m.sense for m in scenario.model.all_metrics if m.result_name == o) for o in objectives]
    record = StudyRecord(objectives, senses, scenario.model.settling.result_name)
    problem = Problem(scenario, budget=budget, spec=pareto_spec(scenario, spec, floors),
                      listeners=[record, *listeners], executor=executor,
                      prefilter=make_prefilter(prefilter, scenario))
    if record_to is not None:
        _record(problem, record_to)
    starts = reference_designs(scenario)
    if initial is not None and len(initial):
        starts = np.concatenate([starts, np.asarray(initial, dtype=np.float64).reshape(-1, problem.n_var)])
    starts = np.unique(np.clip(starts, problem.lower, problem.upper), axis=0)
    try:
        problem.evaluate(starts[: budget])
        record.mark()
        search_extremes(problem, record.minimised, len(objectives), extremes, seed, record.batches,
                        on_done=record.mark)
        logged = default_logged(scenario, objectives) if log_objectives is None else list(log_objectives)
        with phase_budget(problem, budget - refinement.evaluations(budget)):
            _evolve(problem, record, pop_size, seed, logged)
        record.mark()
        refine_front(problem, record, pop_size, seed, refinement)
    except BudgetExhausted:
        record.mark()
    return _front(record, problem.evaluations, reference_point), problem, record


@contextmanager
def phase_budget(problem, limit: int):
    """``problem`` stops at ``limit`` evaluations inside the block (an exhausted phase ends quietly)."""
    full = problem.budget
    problem.budget = min(full, limit)
    try:
        yield
    except BudgetExhausted:
        if problem.budget == full:  # the study's own budget is spent, not only the phase's
            raise
    finally:
        problem.budget = full


def default_logged(scenario, objectives) -> list[str]:
    """The settling time, if it is an objective: seen as its logarithm, NSGA spreads its points
    over ratios (31 to 62 s counts as much as 600 to 1200 s) instead of over the slow tail."""
    settling = scenario.model.settling.result_name
    return [settling] if settling in objectives else []


def _record(problem, run) -> None:
    from formation.runs.records import Recorder, load_cache

    names = problem.metric_names
    problem.cache = load_cache(run.records, problem, names)
    problem.listeners.insert(0, Recorder(run.records, problem, names, set(problem.cache)))


def _evolve(problem, record: StudyRecord, pop_size: int, seed: int, log_objectives) -> None:
    """NSGA-II / NSGA-III from the non-dominated designs found so far, until the budget is spent."""
    from pymoo.core.callback import Callback
    from pymoo.core.problem import Problem as PymooProblem
    from pymoo.optimize import minimize

    k = len(record.objectives)
    logged = np.array([o in log_objectives for o in record.objectives])

    def algorithm_view(minimised):
        return np.where(logged, np.log(np.maximum(minimised, 1e-12)), minimised)

    class Adapter(PymooProblem):
        def __init__(self):
            super().__init__(n_var=problem.n_var, n_obj=k, n_ieq_constr=len(problem.constraint_names),
                             xl=problem.lower, xu=problem.upper)

        def _evaluate(self, X, out, *args, **kwargs):
            evaluation = problem.evaluate(np.clip(X, problem.lower, problem.upper))
            out["F"] = algorithm_view(record.minimised(evaluation))
            out["G"] = evaluation.constraints

    class Generations(Callback):
        def notify(self, algorithm):
            record.mark()

    if problem.remaining <= 0:
        return
    first = _first_population(record, algorithm_view, pop_size, problem, np.random.default_rng(seed))
    minimize(Adapter(), _algorithm(k, pop_size, first), termination=("n_eval", problem.budget),
             seed=seed, callback=Generations(), verbose=False)


ELITE_SHARE = 0.2
"""Largest part of the first population taken from the designs found before NSGA.

More makes NSGA crowd round those designs (mostly the fast end): with half
the population and no clearance search, README's ceiling study reached only
34 m of clearance on seed 0."""


def _first_population(record, algorithm_view, pop_size: int, problem, rng):
    """The non-dominated designs so far (at most ``ELITE_SHARE`` of the population, ends kept),
    the rest uniform within the bounds.

    The known designs carry their objectives and constraints, so pymoo does
    not evaluate them again.
    """
    from pymoo.core.population import Population

    design, minimised, feasible, constraints = record.stacked()
    rows = np.flatnonzero(feasible)
    front = rows[non_dominated(minimised[rows])] if len(rows) else rows
    elites = max(2, int(ELITE_SHARE * pop_size))
    if len(front) > elites:
        order = front[np.argsort(minimised[front, 0], kind="stable")]
        front = order[np.unique(np.linspace(0, len(order) - 1, elites).round().astype(int))]
    fill = rng.uniform(problem.lower, problem.upper, size=(pop_size - len(front), problem.n_var))
    evaluated = Population.new("X", design[front], "F", algorithm_view(minimised[front]),
                               "G", constraints[front])
    for individual in evaluated:
        individual.evaluated.update(["F", "G", "H"])
    return Population.merge(evaluated, Population.new("X", fill))


def _algorithm(n_objectives: int, pop_size: int, sampling):
    if n_objectives == 2:
        from pymoo.algorithms.moo.nsga2 import NSGA2

        return NSGA2(pop_size=pop_size, sampling=sampling)
    from pymoo.algorithms.moo.nsga3 import NSGA3
    from pymoo.util.ref_dirs import get_reference_directions

    directions = get_reference_directions("energy", n_objectives, pop_size, seed=1)
    return NSGA3(ref_dirs=directions, pop_size=pop_size, sampling=sampling)


def _front(record: StudyRecord, evaluations: int, reference_point=None) -> Front:
    """The non-dominated feasible set of ``record``, sorted by the first objective."""
    design, minimised, feasible, _ = record.stacked()
    index = np.flatnonzero(feasible)
    rows = index[non_dominated(minimised[index])]
    rows = rows[np.argsort(minimised[rows, 0], kind="stable")]
    reference = (default_reference_point(minimised[index]) if reference_point is None
                 else as_minimised(np.asarray(reference_point, dtype=np.float64), record.senses))
    hypervolume = _hypervolume_history(minimised, feasible, record.counts, reference)
    knee = knee_point(minimised[rows]) if len(rows) else -1
    values = as_minimised(minimised[rows], record.senses)  # the sign flip is its own inverse
    return Front(list(record.objectives), list(record.senses), design[rows], values, rows, knee,
                 hypervolume, reference, evaluations, list(record.counts))






def _hypervolume_history(points, feasible, counts, reference) -> list[float]:
    """Hypervolume of the feasible points among the first ``count`` evaluated, for each of ``counts``."""
    return [hypervolume(points[:count][feasible[:count]], reference) for count in counts]
