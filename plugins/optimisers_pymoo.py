"""Population and direct-search optimisers from pymoo: GA, DE, CMA-ES, pattern search.

Each generation's population is one batched engine call. ``termination`` is
given to ``minimize`` (not to the algorithm, which would drop it), and the
seed is drawn from the study's generator, so a seed gives the same run bit
for bit.
"""

from __future__ import annotations

import numpy as np

from formation.optimiser import LOCAL_PARAMS, MAX_POPULATION, BudgetExhausted, Optimiser
from formation.params import Param


def _pymoo_problem(problem, sees_constraints):
    from pymoo.core.problem import Problem as PymooProblem

    width = len(problem.constraint_names) if (problem.constrained and sees_constraints) else 0

    class Adapter(PymooProblem):
        def __init__(self):
            super().__init__(n_var=problem.n_var, n_obj=1, n_ieq_constr=width,
                             xl=problem.lower, xu=problem.upper)

        def _evaluate(self, X, out, *args, **kwargs):
            evaluation = problem.evaluate(np.clip(X, problem.lower, problem.upper))
            if width:
                out["F"] = evaluation.objective[:, None]
                out["G"] = evaluation.constraints
            else:
                out["F"] = problem.merit(evaluation)[:, None]

    return Adapter()


def _run(problem, algorithm, budget, rng, sees_constraints):
    from pymoo.optimize import minimize

    seed = int(rng.integers(0, 2**31 - 1))
    try:
        result = minimize(_pymoo_problem(problem, sees_constraints), algorithm,
                          termination=("n_eval", budget), seed=seed, verbose=False,
                          return_least_infeasible=True)
    except BudgetExhausted:
        return None
    return None if result.X is None else np.atleast_2d(result.X)[0]


class GeneticAlgorithm(Optimiser):
    """pymoo ``GA``: tournament selection, simulated binary crossover, polynomial mutation.

    Parameters
    ----------
    pop_size : int
        Population per generation (one batched evaluation).
    """

    sees_constraints = True
    params = (Param("pop_size", "-", "population per generation", 100, kind="int", lower=2,
                    upper=MAX_POPULATION),)

    def search(self, problem, x0, budget, rng):
        from pymoo.algorithms.soo.nonconvex.ga import GA

        return _run(problem, GA(pop_size=self.pop_size, eliminate_duplicates=True), budget, rng, True)


class DifferentialEvolution(Optimiser):
    """pymoo ``DE``.

    Parameters
    ----------
    pop_size : int
        Population per generation.
    variant : str
        DE scheme, e.g. ``DE/rand/1/bin`` or ``DE/best/1/bin``.
    crossover : float
        Crossover probability CR.
    weight : float
        Differential weight F.
    """

    sees_constraints = True
    params = (
        Param("pop_size", "-", "population per generation", 60, kind="int", lower=4,
              upper=MAX_POPULATION),
        Param("variant", "-", "DE scheme", "DE/rand/1/bin", kind="str",
              choices=("DE/rand/1/bin", "DE/best/1/bin", "DE/current-to-best/1/bin", "DE/rand/2/bin")),
        Param("crossover", "-", "crossover probability CR", 0.7, lower=0.0, upper=1.0),
        Param("weight", "-", "differential weight F", 0.6, lower=0.0, upper=2.0),
    )

    def search(self, problem, x0, budget, rng):
        from pymoo.algorithms.soo.nonconvex.de import DE

        algorithm = DE(pop_size=self.pop_size, variant=self.variant, CR=self.crossover, F=self.weight)
        return _run(problem, algorithm, budget, rng, True)


class CMAES(Optimiser):
    """pymoo ``CMAES`` (the ``cma`` package) started at the initial point.

    Parameters
    ----------
    sigma : float
        Initial step size as a fraction of the (normalised) bound range.
    restarts : int
        IPOP restarts with growing population.
    pop_size : int or None
        Population per generation (null: CMA-ES's default).
    """

    params = (
        Param("sigma", "-", "initial step size, fraction of the bound range", 0.25, lower=0.0,
              lower_open=True),
        Param("restarts", "-", "IPOP restarts with growing population", 4, kind="int", lower=0),
        Param("pop_size", "-", "population per generation (null: default)", None, kind="int",
              lower=2, upper=MAX_POPULATION, optional=True),
    )

    def search(self, problem, x0, budget, rng):
        from pymoo.algorithms.soo.nonconvex.cmaes import CMAES as PymooCMAES

        algorithm = PymooCMAES(x0=x0, sigma=self.sigma, restarts=self.restarts,
                               pop_size=self.pop_size, maxfevals=budget, restart_from_best=True)
        return _run(problem, algorithm, budget, rng, False)


class PatternSearch(Optimiser):
    """pymoo Hooke-Jeeves ``PatternSearch`` from the initial point.

    Parameters
    ----------
    starts : int or None
        Multistart count (null: until the budget is spent).
    init_delta : float
        Initial exploration step, relative to the bound range.
    """

    local = True
    params = (
        LOCAL_PARAMS[0],
        Param("init_delta", "-", "initial exploration step, relative to the bound range", 0.25,
              lower=0.0, lower_open=True),
    )

    def search(self, problem, x0, budget, rng):
        from pymoo.algorithms.soo.nonconvex import pattern

        # pymoo 0.6.2 calls exploration_move without its random state, so the order in which
        # it explores the variables comes from fresh OS entropy; give it the study's generator
        explore = pattern.exploration_move
        seeded = np.random.default_rng(int(rng.integers(0, 2**31 - 1)))
        pattern.exploration_move = lambda *args, **kwargs: explore(*args, random_state=seeded, **kwargs)
        try:
            return _run(problem, pattern.PatternSearch(x0=x0, init_delta=self.init_delta), budget,
                        rng, False)
        finally:
            pattern.exploration_move = explore
