"""The optimisation problem: objective, penalties, constraints, budget, caching."""

import numpy as np
import pytest

import formation
from formation.studies.problem import BudgetExhausted, Problem

FMINCON = [24.0777, 0.0021, 66.2946, 16.8299, 22.0434, 50.8013]
OBSTACLE_HIT = [20, 30, 50, 20, 0, 50]       # no obstacle repulsion: the swarm flies into it


@pytest.fixture(scope="module")
def paper():
    return formation.load_scenario("paper")


def test_penalty_mode_scores_failures_with_the_penalty(paper):
    evaluation = Problem(paper, budget=10).evaluate([FMINCON, OBSTACLE_HIT])
    assert round(evaluation.objective[0], 1) == 34.0
    assert evaluation.objective[1] == 1e10
    assert list(evaluation.failure) == [None, "obstacle hit"]
    assert evaluation.constraints.shape == (2, 0)


def test_constraint_mode_turns_failures_into_constraints(paper):
    constrained = formation.load_scenario("paper", overrides={"objective.failure": "constraint"})
    problem = Problem(constrained, budget=10)
    evaluation = problem.evaluate([FMINCON, OBSTACLE_HIT])
    names = problem.constraint_names
    assert evaluation.constraints.shape == (2, len(names))
    assert np.all(evaluation.constraints[0] <= 0) and evaluation.feasible[0]
    hit = names.index("obstacle hit margin")
    assert evaluation.constraints[1, hit] > 0 and not evaluation.feasible[1]
    assert evaluation.objective[1] < 1e10, "no 1e10 cliff in constraint mode"


def test_clearance_floor_is_a_constraint(paper):
    scenario = formation.load_scenario("paper", overrides={
        "objective.failure": "constraint",
        "objective.constraints": [{"metric": "min_obstacle_distance", "min": 7.0}]})
    problem = Problem(scenario, budget=5)
    evaluation = problem.evaluate([FMINCON])
    column = problem.constraint_names.index("min_obstacle_distance >= 7")
    clearance = evaluation.metrics["min_obstacle_distance"][0]
    assert evaluation.constraints[0, column] == pytest.approx(7.0 - clearance)
    assert evaluation.feasible[0] == (clearance >= 7.0)


def test_budget_truncates_and_raises(paper):
    problem = Problem(paper, budget=2)
    with pytest.raises(BudgetExhausted):
        problem.evaluate([FMINCON, FMINCON, FMINCON])
    assert problem.evaluations == 2
    with pytest.raises(BudgetExhausted):
        problem.evaluate([FMINCON])


def test_cap_censors_slow_candidates_without_touching_the_scenario(paper):
    capped = formation.load_scenario("paper", overrides={"objective.cap": 20.0})
    evaluation = Problem(capped, budget=3).evaluate([FMINCON])
    assert 20.0 <= evaluation.objective[0] < 20.2 and not evaluation.settled[0]
    assert paper.model.settling_cap is None
    assert round(formation.simulate(capped, FMINCON).settling_time[0], 1) == 34.0


def test_cache_replays_without_simulating(paper, monkeypatch):
    first = Problem(paper, budget=5)
    evaluation = first.evaluate([FMINCON])
    cache = {tuple(evaluation.design[0]): evaluation.take([0])}
    replay = Problem(paper, budget=5, cache=cache)
    monkeypatch.setattr("formation.studies.problem.simulate", lambda *a, **k: pytest.fail("simulated"))
    again = replay.evaluate([FMINCON])
    assert again.objective[0] == evaluation.objective[0] and replay.evaluations == 1


def test_best_prefers_feasible_points(paper):
    problem = Problem(paper, budget=5)
    problem.evaluate([OBSTACLE_HIT, FMINCON])
    assert problem.best.feasible and round(problem.best.objective, 1) == 34.0
    assert problem.best.evaluation == 1


class RejectObstacleless:
    """A prefilter that rejects designs without obstacle repulsion (x5 == 0)."""

    reason = "no obstacle gain"

    def unstable(self, design):
        return design[:, 4] == 0


def test_prefilter_rejects_without_simulating(paper, monkeypatch):
    problem = Problem(paper, budget=5, prefilter=RejectObstacleless())
    calls = []
    import formation.studies.problem as module
    real = module.simulate
    monkeypatch.setattr(module, "simulate", lambda s, d, **k: calls.append(len(d)) or real(s, d, **k))
    evaluation = problem.evaluate([FMINCON, OBSTACLE_HIT])
    assert calls == [1] and problem.rejected == 1 and problem.evaluations == 2
    assert evaluation.failure == [None, "no obstacle gain"]
    assert evaluation.objective[1] == 1e10 and not evaluation.feasible[1]
