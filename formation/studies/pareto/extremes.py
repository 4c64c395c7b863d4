"""The ends of a Pareto front: start designs and single-objective searches for each extreme.

A multi-objective algorithm spreads its points by crowding distance, so the
ends of the front (the fastest design, the one with the most clearance) get
few of them and are found late or not at all. A study therefore begins with

1. the *start designs*: the scenario's initial point and reference designs
   and any designs of earlier runs (:func:`designs_from_runs`), evaluated as
   one batch;
2. one single-objective search per objective (an optimiser plug-in, CMA-ES
   by default, on :class:`ObjectiveView`), started from the best start design
   for that objective, with that objective's :attr:`ExtremeSearch.share` of
   the budget; its evaluations are the study's like any other.

The multi-objective algorithm then starts from the non-dominated designs
found so far (:mod:`formation.studies.pareto.front`).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from formation.errors import ExtremesError
from formation.studies.problem import Best, BudgetExhausted, Evaluation


def default_shares(n_objectives: int) -> tuple:
    """0.25 of the budget for the first objective's extreme, 0.05 for each other one.

    The first objective (the settling time, in the usual order) is the end
    NSGA misses by several seconds; the clearance end it reaches by itself
    once its search has put one design there (README, "The trade-off").
    """
    return (0.25, *[0.05] * (n_objectives - 1))


@dataclass(frozen=True)
class ExtremeSearch:
    """How much of a study's budget goes to each objective's extreme, and with what.

    Attributes
    ----------
    method : str
        Optimiser plug-in (``cmaes``, ``de``, ``ga``, ...); ``"none"`` for no search.
    share : tuple of float or None
        Part of the budget for each objective's search, in objective order
        (0 for none); one value is split equally between the objectives.
        The shares add up to less than 1. ``None``: :func:`default_shares`.
    options : dict
        The optimiser's parameters.
    """

    method: str = "cmaes"
    share: tuple | None = None
    options: dict = field(default_factory=dict)

    @property
    def enabled(self) -> bool:
        return self.method != "none" and (self.share is None or sum(self.share) > 0.0)

    def shares(self, n_objectives: int) -> list[float]:
        """Each objective's part of the budget, shape (k,)."""
        share = default_shares(n_objectives) if self.share is None else tuple(self.share)
        if len(share) == 1:
            share = (share[0] / n_objectives,) * n_objectives
        if len(share) != n_objectives or min(share) < 0.0 or sum(share) >= 1.0:
            raise ExtremesError(f"--extreme-share: expected one number or {n_objectives} (one per "
                                f"objective), each >= 0, together < 1, got {','.join(map(str, share))}")
        return list(share)

    def as_dict(self) -> dict:
        return {"method": self.method, "share": None if self.share is None else list(self.share),
                "options": dict(self.options)}


class ObjectiveView:
    """A problem seen as the single-objective problem of one of its objectives.

    Every evaluation goes through ``problem`` (its budget, cache, listeners
    and record); only the ``objective`` column of what comes back is
    replaced, and the view keeps its own budget, best point and history, as
    :func:`formation.optimiser.optimise` expects of a problem.

    Parameters
    ----------
    problem : Problem
    column : callable
        ``column(evaluation) -> (B,)``: the objective to minimise.
    budget : int
        Evaluations this view may spend.
    x0 : ndarray, shape (n,)
        Where a local method starts.
    """

    def __init__(self, problem, column, budget: int, x0: np.ndarray):
        self._problem = problem
        self._column = column
        self._start = problem.evaluations
        self.budget = int(budget)
        self.x0 = np.asarray(x0, dtype=np.float64)
        self.best = Best()
        self.history: list[float] = []

    def __getattr__(self, name):
        return getattr(self._problem, name)

    @property
    def evaluations(self) -> int:
        return self._problem.evaluations - self._start

    @property
    def remaining(self) -> float:
        return min(self.budget - self.evaluations, self._problem.remaining)

    def evaluate(self, design) -> Evaluation:
        design = np.atleast_2d(np.asarray(design, dtype=np.float64))
        room = int(self.remaining)
        if room <= 0:
            raise BudgetExhausted
        first = self.evaluations
        result = self._problem.evaluate(design[:room])
        result = dataclasses.replace(result, objective=self._column(result))
        for i in range(len(result)):
            violation = float(np.sum(np.maximum(result.constraints[i], 0.0)))
            self.best.offer(result.design[i], result.objective[i], result.feasible[i], violation, first + i)
            self.history.append(self.best.objective)
        if room < len(design):
            raise BudgetExhausted
        return result


def search_extremes(problem, minimised_of, n_objectives: int, extremes: ExtremeSearch, seed: int,
                    known: list[Evaluation], on_done=None) -> None:
    """One single-objective search per objective, each from the best known design for it.

    Parameters
    ----------
    problem : Problem
    minimised_of : callable
        ``minimised_of(evaluation) -> (B, k)``: the objectives in minimisation form.
    n_objectives : int
    extremes : ExtremeSearch
    seed : int
        Objective ``j`` is searched with seed ``seed + j``.
    known : list of Evaluation
        Everything evaluated so far (grows as the searches evaluate).
    on_done : callable, optional
        Called after each search (to record the hypervolume).
    """
    from formation.optimiser import optimise
    from formation.registry import registry

    if not extremes.enabled:
        return
    for j, share in enumerate(extremes.shares(n_objectives)):
        budget = min(int(share * problem.budget), int(problem.remaining))
        if budget <= 0:
            continue
        column = (lambda e, j=j: minimised_of(e)[:, j])
        view = ObjectiveView(problem, column, budget, best_known(known, column, problem.x0))
        optimiser = registry().get("optimisers", extremes.method)(**extremes.options)
        optimise(view, optimiser, seed + j)
        if on_done is not None:
            on_done()


def best_known(known: list[Evaluation], column, fallback: np.ndarray) -> np.ndarray:
    """The feasible design of ``known`` with the lowest ``column`` (``fallback`` if none)."""
    best, value = fallback, np.inf
    for evaluation in known:
        values = np.where(evaluation.feasible, column(evaluation), np.inf)
        i = int(np.argmin(values)) if len(values) else 0
        if len(values) and values[i] < value:
            best, value = evaluation.design[i], values[i]
    return np.array(best, dtype=np.float64)


def reference_designs(scenario) -> np.ndarray:
    """The scenario's initial point and reference designs, shape (R, n)."""
    references = [np.asarray(r["design"], dtype=np.float64) for r in scenario.references]
    rows = [scenario.design.initial, *references]
    return np.unique(np.array(rows, dtype=np.float64), axis=0)


def designs_from_runs(paths, scenario) -> np.ndarray:
    """The best designs of earlier runs, shape (M, n).

    A directory of ``formation pareto`` gives its front (``front.csv``, the
    union front of a ``--seeds`` study); one of ``formation optimize`` its
    ``best.yaml``.

    Raises
    ------
    ExtremesError
        A directory with neither file, or with designs of other variables.
    """
    rows = []
    for path in map(Path, paths):
        if (path / "front.csv").is_file():
            rows.extend(_front_designs(path / "front.csv", scenario.design.names))
        elif (path / "best.yaml").is_file():
            rows.append(_best_design(path / "best.yaml", scenario))
        else:
            raise ExtremesError(f"--init-from: expected a run directory of formation pareto (front.csv) "
                            f"or formation optimize (best.yaml), got {str(path)!r}")
    return np.array(rows, dtype=np.float64).reshape(-1, len(scenario.design))


def _front_designs(path: Path, names) -> list[np.ndarray]:
    """The designs of a ``front.csv`` (a regular file within the run-file limit)."""
    import csv
    import io

    from formation.errors import RunFileError
    from formation.runs.files import read_text

    try:
        reader = csv.DictReader(io.StringIO(read_text(path), newline=""))
        missing = [n for n in names if n not in (reader.fieldnames or [])]
        if missing:
            raise ExtremesError(f"--init-from: {path} has no column {missing[0]!r}; expected the design "
                                f"variables of this scenario ({', '.join(names)})")
        return [np.array([float(row[n]) for n in names]) for row in reader]
    except (RunFileError, csv.Error, ValueError, TypeError) as exc:
        if isinstance(exc, ExtremesError):
            raise
        raise ExtremesError(f"--init-from: {path}: not a front formation wrote ({exc})") from None


def _best_design(path: Path, scenario) -> np.ndarray:
    from formation.scenario.loading import load_scenario

    design = load_scenario(path).design
    if design.names != scenario.design.names:
        raise ExtremesError(f"--init-from: {path} sets the variables {', '.join(design.names)}; expected "
                        f"those of this scenario ({', '.join(scenario.design.names)})")
    return np.array(design.initial, dtype=np.float64)
