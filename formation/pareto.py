"""Multi-objective studies: the trade-off between settling time and clearance.

The objectives are metrics of the scenario (``settling_time``,
``min_obstacle_distance``, ``min_agent_distance``, ``control_effort``, ...),
each minimised or maximised according to its metric's ``sense``. Failures
(collision, obstacle hit, never settled) and user floors are constraints
``G <= 0`` that the algorithm handles, never penalty values that distort the
front. pymoo's NSGA-II runs two objectives, NSGA-III three or more; a
generation is one batched evaluation. The front reported is the
non-dominated set of every feasible point evaluated, not only of the last
population.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from .errors import FormationError
from .problem import BudgetExhausted, Evaluation, Problem

ALIASES = {"obstacle_clearance": "min_obstacle_distance", "clearance": "min_obstacle_distance",
           "agent_distance": "min_agent_distance", "separation": "min_agent_distance",
           "effort": "control_effort"}
"""Short names accepted for metrics on the command line."""


class ParetoError(FormationError):
    """Objectives that the scenario does not compute, or too few of them."""


def resolve_metric(scenario, name: str, option: str = "--objectives") -> str:
    """The result name of metric ``name`` (an alias allowed) if the scenario computes it."""
    from .registry import suggest

    known = [m.result_name for m in scenario.model.all_metrics]
    metric = ALIASES.get(name, name)
    if metric not in known:
        raise ParetoError(f"{option}: unknown metric {name!r}{suggest(name, known + list(ALIASES))}; "
                          f"this scenario computes: {', '.join(known)}")
    return metric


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

    def minimised(self) -> np.ndarray:
        return _minimised(self.values, self.senses)


def _minimised(values, senses):
    signs = np.array([1.0 if s == "min" else -1.0 for s in senses])
    return values * signs


def non_dominated(points: np.ndarray) -> np.ndarray:
    """Rows of ``points`` (minimisation, (N, k)) that no other row dominates; duplicates once."""
    from pymoo.util.nds.non_dominated_sorting import NonDominatedSorting

    if len(points) == 0:
        return np.zeros(0, dtype=int)
    _, unique = np.unique(points, axis=0, return_index=True)
    unique = np.sort(unique)
    front = NonDominatedSorting().do(points[unique], only_non_dominated_front=True)
    return np.sort(unique[front])


def knee_point(points: np.ndarray) -> int:
    """Index of the knee of a front (minimisation, (P, k)): farthest from the extremes' hyperplane."""
    if len(points) <= 2:
        return 0
    low, high = points.min(axis=0), points.max(axis=0)
    scaled = (points - low) / np.where(high > low, high - low, 1.0)
    k = points.shape[1]
    extremes = scaled[np.argmin(scaled, axis=0)] if k > 2 else scaled[[np.argmin(scaled[:, 0]),
                                                                        np.argmin(scaled[:, 1])]]
    if k == 2:
        a, b = extremes
        direction = (b - a) / (np.linalg.norm(b - a) or 1.0)
        offset = scaled - a
        distance = np.abs(offset[:, 0] * direction[1] - offset[:, 1] * direction[0])
        below = offset @ np.array([direction[1], -direction[0]])
        distance = np.where(below >= 0, distance, -distance)  # only points towards the ideal count
    else:
        distance = -np.sum(scaled, axis=1)  # closest to the ideal point in many dimensions
    return int(np.argmax(distance))


def run_pareto(scenario, objectives, budget: int, seed: int, pop_size: int = 100,
               floors=(), listeners=()) -> tuple[Front, Problem, list[Evaluation]]:
    """Run NSGA-II (two objectives) or NSGA-III (three or more) on ``scenario``.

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

    Returns
    -------
    Front, Problem, list of Evaluation
        The front, the problem (its evaluation count and listeners) and every batch evaluated.
    """
    from pymoo.core.callback import Callback
    from pymoo.core.problem import Problem as PymooProblem
    from pymoo.optimize import minimize

    senses = [next(m.sense for m in scenario.model.all_metrics if m.result_name == o) for o in objectives]
    spec = dataclasses.replace(scenario.objective, failure="constraint",
                               constraints=tuple(scenario.objective.constraints) + tuple(floors))
    problem = Problem(scenario, budget=budget, spec=spec, listeners=list(listeners))
    batches: list[Evaluation] = []
    settling = scenario.model.settling.result_name

    def values_of(evaluation):
        columns = []
        for name in objectives:
            column = evaluation.metrics[name].astype(np.float64)
            if name == settling:
                column = np.where(evaluation.settled, column, evaluation.objective)
            columns.append(column)
        return np.nan_to_num(np.stack(columns, axis=1), nan=1e10, posinf=1e10, neginf=-1e10)

    class Adapter(PymooProblem):
        def __init__(self):
            super().__init__(n_var=problem.n_var, n_obj=len(objectives),
                             n_ieq_constr=len(problem.constraint_names), xl=problem.lower, xu=problem.upper)

        def _evaluate(self, X, out, *args, **kwargs):
            evaluation = problem.evaluate(np.clip(X, problem.lower, problem.upper))
            batches.append(evaluation)
            out["F"] = _minimised(values_of(evaluation), senses)
            out["G"] = evaluation.constraints

    class Generations(Callback):
        def __init__(self):
            super().__init__()
            self.counts = []

        def notify(self, algorithm):
            self.counts.append(problem.evaluations)

    generations = Generations()
    try:
        minimize(Adapter(), _algorithm(len(objectives), pop_size), termination=("n_eval", budget),
                 seed=seed, callback=generations, verbose=False)
    except BudgetExhausted:
        pass
    return _front(objectives, senses, batches, values_of, generations.counts, problem.evaluations), problem, batches


def _algorithm(n_objectives: int, pop_size: int):
    if n_objectives == 2:
        from pymoo.algorithms.moo.nsga2 import NSGA2

        return NSGA2(pop_size=pop_size)
    from pymoo.algorithms.moo.nsga3 import NSGA3
    from pymoo.util.ref_dirs import get_reference_directions

    directions = get_reference_directions("energy", n_objectives, pop_size, seed=1)
    return NSGA3(ref_dirs=directions, pop_size=pop_size)


def _front(objectives, senses, batches, values_of, generation_counts, evaluations) -> Front:
    design = np.concatenate([b.design for b in batches]) if batches else np.zeros((0, 0))
    values = np.concatenate([values_of(b) for b in batches]) if batches else np.zeros((0, len(objectives)))
    feasible = np.concatenate([b.feasible for b in batches]) if batches else np.zeros(0, dtype=bool)
    index = np.flatnonzero(feasible)
    minimised = _minimised(values[index], senses)
    rows = index[non_dominated(minimised)]
    front_min = _minimised(values[rows], senses)
    order = np.argsort(front_min[:, 0], kind="stable")
    rows = rows[order]
    reference = _reference_point(_minimised(values[index], senses))
    hypervolume = _hypervolume_history(_minimised(values, senses), feasible, generation_counts, reference)
    knee = knee_point(_minimised(values[rows], senses)) if len(rows) else -1
    return Front(list(objectives), list(senses), design[rows], values[rows], rows, knee, hypervolume,
                 reference, evaluations)


def _reference_point(points: np.ndarray) -> np.ndarray:
    """A reference point just worse than every feasible point (minimisation)."""
    if len(points) == 0:
        return np.zeros(0)
    worst, best = points.max(axis=0), points.min(axis=0)
    return worst + 0.1 * np.maximum(worst - best, 1e-9)


def _hypervolume_history(points, feasible, counts, reference) -> list[float]:
    from pymoo.indicators.hv import HV

    if len(reference) == 0:
        return [0.0 for _ in counts]
    indicator = HV(ref_point=reference)
    history = []
    for count in counts:
        known = points[:count][feasible[:count]]
        history.append(float(indicator(known)) if len(known) else 0.0)
    return history
