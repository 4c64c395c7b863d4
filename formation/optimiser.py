"""The optimiser contract and the driver that runs one on a problem.

Algorithms drive, problems answer: an optimiser sees a problem only through
the :class:`ProblemProtocol` declared here (bounds, initial point, batched
``evaluate``, ``merit``, the budget left), never the concrete
:class:`formation.studies.problem.Problem` that simulates a scenario; the driver
:func:`optimise` depends on the protocol alone, so this module is a contract
(docs/architecture.md, "Layers") that imports no problem, scenario or engine.

An optimiser plug-in (group ``formation.optimisers``) subclasses
:class:`Optimiser`, declares its options as ``params`` (stored verbatim,
settable from the command line) and implements one method, :meth:`search`,
which calls ``problem.evaluate`` with batches ``(B, n)`` until it converges or
the problem raises :class:`BudgetExhausted`. It must draw
every random number from the ``rng`` it is given, so the same seed gives the
same run bit for bit. It never sees scenarios, terms or the engine: only the
problem's bounds, initial point, evaluations and constraints.

The driver runs a method from the scenario's initial point first and, when
it stops before the budget is spent, starts it again from a seeded uniform
draw within the bounds (a population method reseeds its population), so
every method of a comparison spends the same budget. Local methods
(``local = True``) also accept ``starts: N``, which shares the budget
equally between exactly N runs.
"""

from __future__ import annotations

import time
from abc import ABC, abstractmethod
from dataclasses import dataclass
from typing import ClassVar, Protocol, runtime_checkable

import numpy as np

from formation.errors import BudgetExhausted
from formation.interfaces import Component
from formation.params import Param


@dataclass
class Evaluation:
    """Results of one batch, every array with leading dimension B.

    Attributes
    ----------
    design : ndarray, shape (B, n)
    objective : ndarray, shape (B,)
        What the optimiser minimises (penalties applied in penalty mode).
    constraints : ndarray, shape (B, m)
        ``g <= 0`` when satisfied; ``m = 0`` in penalty mode.
    feasible : ndarray of bool, shape (B,)
        No failure and every constraint satisfied.
    failure : list of (str or None)
    settled : ndarray of bool
    metrics : dict of str to ndarray (B,)
    wall_time : ndarray, shape (B,)
        Seconds of the batch's simulation, shared equally.
    """

    design: np.ndarray
    objective: np.ndarray
    constraints: np.ndarray
    feasible: np.ndarray
    failure: list
    settled: np.ndarray
    metrics: dict[str, np.ndarray]
    wall_time: np.ndarray

    def __len__(self) -> int:
        return len(self.objective)

    def take(self, rows) -> "Evaluation":
        rows = np.asarray(rows)
        return Evaluation(self.design[rows], self.objective[rows], self.constraints[rows],
                          self.feasible[rows], [self.failure[i] for i in rows], self.settled[rows],
                          {k: v[rows] for k, v in self.metrics.items()}, self.wall_time[rows])


@runtime_checkable
class ProblemProtocol(Protocol):
    """What an optimiser (and :func:`optimise`) may use of a problem: the problem answers.

    Attributes
    ----------
    n_var : int
    names : list of str
    lower, upper, x0 : ndarray (n,)
        Bounds and initial point of the raw design vector.
    fd_steps : ndarray (n,)
        Relative forward-difference step per variable, ``nan`` where the
        design vector gives none.
    constrained : bool
        Failures and bounds are constraints (``evaluate`` fills ``constraints``).
    constraint_names : list of str
        One per column of ``Evaluation.constraints``.
    budget : int or None
    evaluations : int
    remaining : float
        Evaluations left (``inf`` without a budget).
    best
        The best evaluation so far (``design``, ``objective``, ``feasible``).
    history : list of float
        Best objective after each evaluation.
    """

    n_var: int
    names: list
    lower: np.ndarray
    upper: np.ndarray
    x0: np.ndarray
    fd_steps: np.ndarray
    constrained: bool
    constraint_names: list
    budget: int | None
    evaluations: int
    remaining: float
    best: object
    history: list

    def evaluate(self, design) -> Evaluation:
        """Evaluate a batch ``(B, n)`` or one ``(n,)`` vector; raises :class:`BudgetExhausted`."""

    def merit(self, evaluation: Evaluation) -> np.ndarray:
        """One number per row for an optimiser that cannot see constraints."""


class Optimiser(Component, ABC):
    """Base of every optimiser plug-in.

    Class attributes
    ----------------
    local : bool
        A local method started from a point (multistart applies).
    sees_constraints : bool
        Handles ``problem.constrained`` constraints itself; otherwise it is
        given ``problem.merit`` (penalised) values.
    gradient_based : bool
        Follows finite-difference gradients: a study gives it a settling time continuous
        in the design where the scenario's moves in whole steps
        (:mod:`formation.studies.smooth`), and a ``rel_step`` option for it.
    """

    local: ClassVar[bool] = False
    sees_constraints: ClassVar[bool] = False
    gradient_based: ClassVar[bool] = False

    @abstractmethod
    def search(self, problem: ProblemProtocol, x0: np.ndarray, budget: int, rng: np.random.Generator):
        """Minimise from ``x0`` (n,) using at most ``budget`` evaluations.

        Returns the point the method itself would return (n,), or ``None``;
        the study reports the best *evaluated* point either way.
        """


MAX_POPULATION = 100_000
"""Upper bound of every population and batch size an optimiser declares: one batch of this
many candidates already holds hundreds of MB of per-candidate state; more is a typo."""

LOCAL_PARAMS = (Param("starts", "-", "number of starting points, the initial point first, then "
                      "seeded uniform draws (null: start again after each convergence until the "
                      "budget is spent)", None, kind="int", lower=1, optional=True),)


@dataclass
class OptimisationResult:
    """What a run found.

    Attributes
    ----------
    best_design : ndarray (n,)
        Best evaluated point (feasible first, then lowest objective).
    best_objective : float
    feasible : bool
    evaluations : int
    returned : list of ndarray
        The point each start's method returned (may differ from the best
        evaluated one, as the paper's fmincon did).
    history : ndarray
        Best objective after each evaluation (for convergence plots).
    wall_time : float
        Seconds.
    """

    best_design: np.ndarray
    best_objective: float
    feasible: bool
    evaluations: int
    returned: list
    history: np.ndarray
    wall_time: float


def optimise(problem: ProblemProtocol, optimiser: Optimiser, seed: int) -> OptimisationResult:
    """Run ``optimiser`` on ``problem`` with the problem's budget and ``seed``."""
    if problem.budget is None:
        raise ValueError("an optimisation needs a budget (Problem(budget=N))")
    rng = np.random.default_rng(seed)
    # a method that stops early starts again (a local one from a new point), so every method
    # of a comparison spends the same budget; only an explicit `starts: N` limits the runs
    starts = getattr(optimiser, "starts", None)
    begin = time.perf_counter()
    returned = []
    x0 = problem.x0
    k = 0
    while problem.remaining > 0 and (starts is None or k < starts):
        share = int(problem.remaining) if starts is None else int(problem.remaining) // (starts - k)
        if share <= 0:
            break
        before = problem.evaluations
        try:
            returned.append(optimiser.search(_Slice(problem, before + share), x0, share, rng))
        except BudgetExhausted:
            returned.append(None)
        if problem.evaluations == before:  # a start that evaluates nothing would loop for ever
            break
        k += 1
        x0 = rng.uniform(problem.lower, problem.upper)
    best = problem.best
    return OptimisationResult(best.design, best.objective, best.feasible, problem.evaluations,
                              returned, np.array(problem.history), time.perf_counter() - begin)


class _Slice:
    """The problem as one start of a multistart sees it: a budget ending at ``stop_at``."""

    def __init__(self, problem: ProblemProtocol, stop_at: int):
        self._problem = problem
        self._stop_at = stop_at

    def __getattr__(self, name):
        return getattr(self._problem, name)

    @property
    def remaining(self):
        return self._stop_at - self._problem.evaluations

    def evaluate(self, design):
        design = np.atleast_2d(design)
        room = self.remaining
        if room <= 0:
            raise BudgetExhausted
        result = self._problem.evaluate(design[:room])
        if room < len(design):
            raise BudgetExhausted
        return result
