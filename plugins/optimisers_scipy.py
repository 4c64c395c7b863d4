"""Local optimisers from scipy: interior point (trust-constr), SLSQP, Nelder-Mead.

The gradient methods use a forward-difference Jacobian computed MATLAB's
way, ``h_i = rel_i * max(|x_i|, 1)`` (scipy's ``finite_diff_rel_step`` is
``rel * |x|`` and tiny at 0), with one relative step per variable taken from
the design vector's ``fd_step`` entries or the ``rel_step`` option. The ``n``
probes of one gradient are one batched engine call. A probe that would leave
the bounds steps backwards instead, as fmincon does.
"""

from __future__ import annotations

import warnings

import numpy as np
from scipy import optimize

from formation.optimiser import LOCAL_PARAMS, Optimiser
from formation.params import Param

REL_STEP = Param("rel_step", "-", "relative forward-difference step per variable, h = rel * max(|x|, 1); "
                 "null: the design vector's fd_step entries (0.01 where absent)", None,
                 kind="vector", optional=True)


class _Differences:
    """Objective, constraints and their forward differences, memoised by point."""

    def __init__(self, problem, rel_step):
        self.problem = problem
        self.rel = self._steps(problem, rel_step)
        self.values: dict[bytes, tuple[float, np.ndarray]] = {}
        self.slopes: dict[bytes, tuple[np.ndarray, np.ndarray]] = {}

    @staticmethod
    def _steps(problem, rel_step):
        if rel_step is not None:
            rel = np.asarray(rel_step, dtype=np.float64)
            if rel.size == 1:
                rel = np.full(problem.n_var, float(rel[0]))
            if rel.size != problem.n_var:
                raise ValueError(f"rel_step: expected 1 or {problem.n_var} values, got {rel.size}")
            return rel
        steps = problem.fd_steps
        return np.where(np.isnan(steps), 0.01, steps)

    def _store(self, evaluation):
        merit = self.problem.merit(evaluation)
        for i in range(len(evaluation)):
            self.values[evaluation.design[i].tobytes()] = (float(merit[i]), evaluation.constraints[i])

    def value(self, x):
        x = np.asarray(x, dtype=np.float64)
        key = x.tobytes()
        if key not in self.values:
            # trust-constr's barrier steps may touch a bound within rounding: evaluate inside
            inside = np.clip(x, self.problem.lower, self.problem.upper)
            evaluation = self.problem.evaluate(inside[None, :])
            self.values[key] = (float(self.problem.merit(evaluation)[0]), evaluation.constraints[0])
        return self.values[key]

    def objective(self, x):
        return self.value(x)[0]



    def constraints(self, x):
        return self.value(x)[1]

    def gradient(self, x):
        x = np.asarray(x, dtype=np.float64)
        key = x.tobytes()
        if key not in self.slopes:
            f0, g0 = self.value(x)
            h = self.rel * np.maximum(np.abs(x), 1.0)
            h = np.where(x + h > self.problem.upper, -h, h)
            probes = x[None, :] + np.diag(h)
            evaluation = self.problem.evaluate(probes)
            self._store(evaluation)
            merit = self.problem.merit(evaluation)
            grad = (merit - f0) / h
            jac = ((evaluation.constraints - g0[None, :]) / h[:, None]).T
            self.slopes[key] = (grad, jac)
        return self.slopes[key]


class InteriorPoint(Optimiser):
    """scipy ``trust-constr`` (its interior-point algorithm with bounds), MATLAB-style differences.

    Parameters
    ----------
    starts : int or None
        Multistart: the initial point, then seeded uniform draws (null: until
        the budget is spent).
    rel_step : list of float or None
        Relative forward-difference steps (see the module docstring).
    initial_radius : float
        Initial trust radius, in design units.
    initial_barrier : float
        Initial barrier parameter and tolerance. 0.01 (scipy's default is
        0.1) lets the iterates approach the bounds, where the paper's optimum
        lies (x2 = 0.0021).
    """

    local = True
    sees_constraints = True
    gradient_based = True
    params = LOCAL_PARAMS + (
        REL_STEP,
        Param("initial_radius", "-", "initial trust-region radius (design units)", 1.0,
              lower=0.0, lower_open=True),
        Param("initial_barrier", "-", "initial barrier parameter of the interior-point method", 0.01,
              lower=0.0, lower_open=True),
    )

    def search(self, problem, x0, budget, rng):
        diff = _Differences(problem, self.rel_step)
        constraints = []
        if problem.constrained:
            width = len(problem.constraint_names)
            constraints = [optimize.NonlinearConstraint(diff.constraints, -np.inf, np.zeros(width),
                                                        jac=lambda x: diff.gradient(x)[1])]
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            result = optimize.minimize(
                diff.objective, x0, method="trust-constr", jac=lambda x: diff.gradient(x)[0],
                bounds=optimize.Bounds(problem.lower, problem.upper, keep_feasible=True),
                constraints=constraints,
                options={"maxiter": 10 * budget + 10, "initial_tr_radius": self.initial_radius,
                         "initial_barrier_parameter": self.initial_barrier,
                         "initial_barrier_tolerance": self.initial_barrier, "verbose": 0})
        return np.clip(result.x, problem.lower, problem.upper)


class SLSQP(Optimiser):
    """scipy ``SLSQP`` with MATLAB-style forward differences.

    Parameters
    ----------
    starts : int or None
        Multistart count (null: until the budget is spent).
    rel_step : list of float or None
        Relative forward-difference steps.
    """

    local = True
    sees_constraints = True
    gradient_based = True
    params = LOCAL_PARAMS + (REL_STEP,)

    def search(self, problem, x0, budget, rng):
        diff = _Differences(problem, self.rel_step)
        constraints = []
        if problem.constrained:
            constraints = [{"type": "ineq", "fun": lambda x: -diff.constraints(x),
                            "jac": lambda x: -diff.gradient(x)[1]}]
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            result = optimize.minimize(diff.objective, x0, method="SLSQP",
                                       jac=lambda x: diff.gradient(x)[0],
                                       bounds=list(zip(problem.lower, problem.upper)),
                                       constraints=constraints, options={"maxiter": budget})
        return np.clip(result.x, problem.lower, problem.upper)


class NelderMead(Optimiser):
    """scipy ``Nelder-Mead`` (adaptive) within the bounds, on penalised values.

    Parameters
    ----------
    starts : int or None
        Multistart count (null: until the budget is spent).
    simplex_size : float
        Initial simplex edge as a fraction of each variable's bound range.
    """

    local = True
    params = LOCAL_PARAMS + (
        Param("simplex_size", "-", "initial simplex edge as a fraction of each bound range", 0.05,
              lower=0.0, lower_open=True, upper=1.0),
    )

    def search(self, problem, x0, budget, rng):
        span = problem.upper - problem.lower
        simplex = [x0]
        for i in range(problem.n_var):
            vertex = x0.copy()
            step = self.simplex_size * span[i]
            vertex[i] = x0[i] + step if x0[i] + step <= problem.upper[i] else x0[i] - step
            simplex.append(vertex)

        def merit(x):
            return float(problem.merit(problem.evaluate(x[None, :]))[0])

        result = optimize.minimize(merit, x0, method="Nelder-Mead",
                                   bounds=list(zip(problem.lower, problem.upper)),
                                   options={"maxfev": budget, "initial_simplex": np.array(simplex),
                                            "adaptive": True, "xatol": 1e-6, "fatol": 1e-6})
        return result.x
