"""Every registered optimiser on a tiny budget: budget, bounds, reproducibility, re-simulation."""

import numpy as np
import pytest

import formation
from formation.optimiser import optimise
from formation.studies.problem import Problem
from formation.registry import registry

METHODS = registry().names("optimisers")
BUDGET = 16


@pytest.fixture(scope="module")
def capped():
    """The paper scenario censored at 60 s so hopeless candidates stop early."""
    return formation.load_scenario("paper", overrides={"objective.cap": 60.0})


def small_options(method):
    return {"ga": {"pop_size": 8}, "de": {"pop_size": 8}, "cmaes": {"pop_size": 6, "restarts": 0},
            "random-search": {"batch": 5}}.get(method, {})


def run(scenario, method, seed=0, budget=BUDGET):
    problem = Problem(scenario, budget=budget)
    optimiser = registry().get("optimisers", method)(**small_options(method))
    return optimise(problem, optimiser, seed), problem


@pytest.mark.parametrize("method", METHODS)
def test_optimiser_respects_budget_and_bounds_and_resimulates(capped, method):
    result, problem = run(capped, method)
    assert 0 < result.evaluations <= BUDGET
    assert len(result.history) == result.evaluations
    assert np.all(np.diff(result.history) <= 0), "best-so-far must never get worse"
    design = result.best_design
    assert np.all(design >= capped.design.lower) and np.all(design <= capped.design.upper)
    again = Problem(capped, budget=1).evaluate(design)
    assert again.objective[0] == result.best_objective


@pytest.mark.parametrize("method", ["random-search", "ga", "interior-point"])
def test_same_seed_same_run_bit_for_bit(capped, method):
    first, _ = run(capped, method, seed=3)
    second, _ = run(capped, method, seed=3)
    assert np.array_equal(first.history, second.history)
    assert np.array_equal(first.best_design, second.best_design)


@pytest.mark.parametrize("method", ["random-search", "ga", "de"])
def test_different_seeds_different_runs(capped, method):
    first, p1 = run(capped, method, seed=1)
    second, p2 = run(capped, method, seed=2)
    assert not np.array_equal(first.best_design, second.best_design)


def test_multistart_splits_the_budget(capped):
    problem = Problem(capped, budget=24)
    optimiser = registry().get("optimisers", "nelder-mead")(starts=3)
    result = optimise(problem, optimiser, seed=0)
    assert result.evaluations <= 24
    assert len(result.returned) == 3


def test_matlab_forward_difference_steps():
    from formation.plugins.optimisers_scipy import _Differences

    scenario = formation.load_scenario("paper", overrides={"objective.cap": 60.0})
    problem = Problem(scenario, budget=None)
    seen = []
    problem.listeners.append(lambda p, e, first: seen.append(e.design.copy()))
    diff = _Differences(problem, None)
    x = np.array([24.0777, 0.0021, 66.2946, 16.8299, 22.0434, 50.8013])
    diff.gradient(x)
    assert len(seen) == 2 and seen[1].shape == (6, 6), "the n probes are one batched evaluation"
    h = np.diag(seen[1] - x)
    expected = np.array([1e-2, 1e-1, 1e-1, 1e-1, 1e-2, 1e-2]) * np.maximum(np.abs(x), 1.0)
    assert np.allclose(h, expected, rtol=1e-12)


def test_local_method_restarts_until_the_budget_is_spent(capped):
    problem = Problem(capped, budget=150)
    result = optimise(problem, registry().get("optimisers", "slsqp")(), seed=0)
    assert result.evaluations == 150
    assert len(result.returned) >= 2, "SLSQP converges well before 150 evaluations"
