"""The last phase of a Pareto study: local steps from the designs of the front.

NSGA converges slowly on the middle of the front: on ``paper`` its
hypervolume grows by about one unit per generation near the end of the
budget, and the designs with 15-35 m of clearance (42-75 s) are where a
study that spends a quarter of its budget on the fastest design falls
behind one that gives NSGA all of it (README, "The trade-off"). The
refinement spends the last :attr:`Refinement.share` of the budget on small
steps from the front's designs instead: every round takes ``pop_size``
designs spread along the front, moves each by a Gaussian step whose size is
drawn log-uniformly between :attr:`Refinement.steps` (parts of each
variable's range), and evaluates them as one batch; the front of the next
round includes whatever they improved.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from formation.errors import RefinementError

SEED_OFFSET = 1000
"""The refinement's generator is seeded with ``seed + SEED_OFFSET``, a stream apart from NSGA's."""


@dataclass(frozen=True)
class Refinement:
    """How much of a study's budget goes to local steps from the front, and how large they are.

    Attributes
    ----------
    share : float
        Part of the budget, spent last (0: no refinement).
    steps : tuple of float
        Smallest and largest step, as parts of each variable's range.
    """

    share: float = 0.15
    steps: tuple = (1e-3, 5e-2)

    def __post_init__(self):
        if not 0.0 <= self.share < 1.0:
            raise RefinementError(f"--refine-share: expected a number >= 0 and < 1, got {self.share}")
        low, high = self.steps
        if not 0.0 < low <= high:
            raise RefinementError(f"refinement steps: expected 0 < smallest <= largest, got {low}, {high}")

    def evaluations(self, budget: int) -> int:
        """The evaluations the refinement keeps for itself out of ``budget``."""
        return int(self.share * budget)

    def as_dict(self) -> dict:
        return {"share": self.share, "steps": list(self.steps)}


def check_shares(refinement: Refinement, extreme_shares) -> None:
    """The extreme searches and the refinement leave part of the budget to NSGA."""
    if refinement.share + sum(extreme_shares) >= 1.0:
        raise RefinementError(f"--refine-share: expected the refinement and the extreme searches to "
                              f"take less than the whole budget together, got {refinement.share} + "
                              f"{sum(extreme_shares):g}")


def refine_front(problem, record, pop_size: int, seed: int, refinement: Refinement) -> None:
    """Local steps from the front's designs, one batch of ``pop_size`` per round, until the budget is spent.

    Parameters
    ----------
    problem : Problem
    record : StudyRecord
        Every evaluation so far; each batch is marked (a hypervolume checkpoint).
    pop_size : int
    seed : int
    refinement : Refinement
    """
    rng = np.random.default_rng(seed + SEED_OFFSET)
    span = problem.upper - problem.lower
    low, high = np.log(refinement.steps)
    while problem.remaining > 0:
        parents = front_designs(record, pop_size)
        if len(parents) == 0:
            return
        size = np.exp(rng.uniform(low, high, size=(len(parents), 1)))
        steps = rng.normal(size=parents.shape) * size * span
        problem.evaluate(np.clip(parents + steps, problem.lower, problem.upper))
        record.mark()


def front_designs(record, count: int) -> np.ndarray:
    """``count`` designs of the feasible front so far, evenly along its first objective, shape (count, n).

    A front of fewer points repeats them in turn; an empty one gives none.
    """
    from formation.studies.pareto.dominance import non_dominated

    design, minimised, feasible, _ = record.stacked()
    rows = np.flatnonzero(feasible)
    if len(rows) == 0:
        return np.zeros((0, design.shape[1] if design.ndim == 2 else 0))
    front = rows[non_dominated(minimised[rows])]
    front = front[np.argsort(minimised[front, 0], kind="stable")]
    if len(front) > count:
        return design[front[np.linspace(0, len(front) - 1, count).round().astype(int)]]
    return design[np.resize(front, count)]
