"""Baselines that every study table must beat."""

from __future__ import annotations


from formation.optimiser import MAX_POPULATION, Optimiser
from formation.params import Param


class RandomSearch(Optimiser):
    """Uniform random points within the bounds, evaluated in batches.

    Parameters
    ----------
    batch : int
        Points per batched evaluation.
    """

    params = (Param("batch", "-", "points per batched evaluation", 256, kind="int", lower=1,
                    upper=MAX_POPULATION),)

    def search(self, problem, x0, budget, rng):
        while problem.remaining > 0:
            size = int(min(self.batch, problem.remaining))
            problem.evaluate(rng.uniform(problem.lower, problem.upper, size=(size, problem.n_var)))
        return None
