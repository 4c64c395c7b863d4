"""Uncertainty sections, evaluation over draws and robust objectives."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest

import formation
from formation.errors import ScenarioError
from formation.studies.problem import Problem
from formation.scenario.robust_spec import RobustError, RobustSpec, Statistic, parse_statistic
from formation.robust.evaluation import evaluate, failure_interval

FMINCON = [24.0777, 0.0021, 66.2946, 16.8299, 22.0434, 50.8013]
GA = [91.9202, 1.5019, 82.4238, 14.4036, 34.2422, 409.6430]
NOISE = "agents.initial.velocity_noise.values"


def paper(**overrides):
    return formation.load_scenario("paper", overrides=overrides or None)


def test_paper_declares_its_own_noise():
    scenario = paper()
    assert scenario.uncertainty.paths == [NOISE]
    draws = scenario.uncertainty.sample(4, seed=7)
    assert [len(d[NOISE]) for d in draws] == [8, 8, 8, 8]
    assert draws != scenario.uncertainty.sample(4, seed=8)


def test_draw_k_does_not_depend_on_the_number_of_draws():
    uncertainty = paper().uncertainty
    assert uncertainty.sample(64, seed=3)[:16] == uncertainty.sample(16, seed=3)


def test_normal_draws_have_the_declared_moments():
    values = np.array([d[NOISE] for d in paper().uncertainty.sample(2000, seed=0)])
    assert abs(values.mean()) < 0.03
    assert abs(values.std() - 1.0) < 0.03


def test_each_draw_resimulates_exactly_with_set():
    scenario = paper()
    result = evaluate(scenario, FMINCON, draws=6, seed=99)
    for k in range(6):
        text = f"{NOISE}={json.dumps(result.values[k][NOISE])}"
        alone = formation.simulate(formation.load_scenario("paper", overrides=[text]), FMINCON)
        assert alone.settling_time[0] == result.settling_time[k] or (
            np.isnan(alone.settling_time[0]) and np.isnan(result.settling_time[k]))
        assert alone.failure[0] == (None if result.failure[k] in (None, "never settled")
                                    else result.failure[k])
        assert alone.min_obstacle_distance[0] == result.metrics["min_obstacle_distance"][k]


def test_designs_batched_equal_designs_alone():
    scenario = paper()
    both = evaluate(scenario, [FMINCON, GA], draws=8, seed=5)
    alone = evaluate(scenario, GA, draws=8, seed=5)
    np.testing.assert_array_equal(both[1].settling_time, alone.settling_time)
    assert both[1].failure == alone.failure


def test_geometry_draws_get_models_of_their_own_and_match_simulate():
    scenario = formation.load_scenario("v-formation")
    result = evaluate(scenario, None, draws=4, seed=2)
    radii = {d["obstacles[0].radius"] for d in result.values}
    assert len(radii) == 4 and all(9.0 <= r <= 11.0 for r in radii)
    for k in range(4):
        alone = formation.simulate(formation.load_scenario("v-formation", overrides=result.values[k]))
        np.testing.assert_array_equal(alone.metrics["min_obstacle_distance"],
                                      result.metrics["min_obstacle_distance"][k:k + 1])


def test_summary_figures_come_from_the_draws():
    result = evaluate(paper(), FMINCON, draws=32, seed=11)
    summary = result.summary(cvar=0.25)
    ok = np.array([f is None for f in result.failure])
    values = result.settling_time[ok]
    assert summary["worst"] == values.max()
    assert summary["mean"] == pytest.approx(values.mean())
    assert summary["median"] == pytest.approx(np.median(values))
    assert summary["cvar"] == pytest.approx(np.sort(values)[-8:].mean())
    assert summary["failures"] == int(np.sum(~ok))


def test_statistics_in_each_sense():
    values = np.array([[1.0, 5.0, np.nan, 3.0, 2.0]])
    assert Statistic("worst").reduce(values)[0] == 5.0
    assert Statistic("worst").reduce(values, "max")[0] == 1.0
    assert Statistic("mean").reduce(values)[0] == pytest.approx(2.75)
    assert Statistic("cvar", 0.5).reduce(values)[0] == pytest.approx(4.0)
    assert Statistic("cvar", 0.5).reduce(values, "max")[0] == pytest.approx(1.5)
    assert Statistic("quantile", 0.5).reduce(values)[0] == pytest.approx(2.5)
    assert np.isnan(Statistic("worst").reduce(np.full((1, 3), np.nan))[0])


def test_parse_statistic():
    assert parse_statistic("quantile:0.95") == Statistic("quantile", 0.95)
    assert parse_statistic("worst") == Statistic("worst")
    for bad in ("best", "cvar:0", "quantile:1.5", "worst:0.1", "cvar:x"):
        with pytest.raises(RobustError, match="--robust"):
            parse_statistic(bad)


def test_failure_interval_is_clopper_pearson():
    low, high = failure_interval(0, 256)
    assert low == 0.0 and high == pytest.approx(1 - 0.025 ** (1 / 256))
    low, high = failure_interval(5, 100)
    assert 0.016 < low < 0.017 and 0.112 < high < 0.113


@pytest.mark.parametrize("section, message", [
    ({"vary": [{"path": "agents.initial.nothing", "distribution": "normal", "std": 1.0}]},
     "no field agents.initial.nothing"),
    ({"vary": [{"path": "obstacles[3].radius", "distribution": "normal", "std": 1.0}]},
     "no field obstacles.3"),
    ({"vary": [{"path": "obstacles[0].radius", "distribution": "normal", "std": -1.0}]},
     "expected numbers >= 0"),
    ({"vary": [{"path": NOISE, "distribution": "normal", "std": [1.0, 2.0]}]}, "shape"),
    ({"vary": [{"path": "obstacles[0].radius", "distribution": "uniform", "low": 3.0}]},
     "high: required"),
    ({"vary": [{"path": "obstacles[0].kind", "distribution": "normal", "std": 1.0}]},
     "expected a numeric field"),
    ({"vary": [{"path": "time.dt", "distribution": "gamma", "std": 1.0}]}, "distribution"),
    ({"samples": [{NOISE: [1.0, 2.0]}]}, "shape"),
    ({"vary": [], "samples": [{NOISE: [0.0] * 8}]}, "exactly one of"),
    ({"vary": [{"path": "design[0].upper", "distribution": "normal", "std": 1.0}]},
     "may not change"),
])
def test_bad_uncertainty_sections_are_named(section, message):
    with pytest.raises(ScenarioError, match="uncertainty") as info:
        paper(uncertainty=section)
    assert message in str(info.value)


def test_a_designed_field_cannot_be_uncertain():
    section = {"vary": [{"path": "controller.schedule.switch_distance", "distribution": "normal",
                         "std": 1.0}]}
    with pytest.raises(ScenarioError, match="set by the design vector"):
        paper(uncertainty=section)


def test_explicit_samples_inline_and_from_a_file(tmp_path):
    measured = [{NOISE: [0.0] * 8}, {NOISE: [0.5] * 8}]
    inline = paper(uncertainty={"samples": measured})
    assert inline.uncertainty.sample() == measured
    with pytest.raises(ScenarioError, match="at most 2 draws"):
        inline.uncertainty.sample(3)
    (tmp_path / "measured.yaml").write_text(json.dumps(measured))
    scenario_file = tmp_path / "mine.yaml"
    tree = dict(paper().tree, uncertainty={"samples_file": "measured.yaml"})
    scenario_file.write_text(json.dumps(tree))
    loaded = formation.load_scenario(scenario_file)
    assert loaded.uncertainty.sample() == measured
    result = evaluate(loaded, FMINCON)
    zero = formation.simulate(paper(**{NOISE: [0.0] * 8}), FMINCON)
    assert result.settling_time[0] == zero.settling_time[0]
    written = loaded.with_design(FMINCON)            # best.yaml carries its samples inline
    assert written["uncertainty"]["samples"] == measured


def test_a_draw_that_breaks_the_scenario_names_the_draw():
    section = {"vary": [{"path": "obstacles[0].radius", "distribution": "normal", "std": 100.0}]}
    scenario = paper(uncertainty=section)
    with pytest.raises(ScenarioError, match=r"draw \d+ makes the scenario invalid"):
        evaluate(scenario, FMINCON, draws=32, seed=0)


def robust_problem(statistic="worst", failure="penalty", race=True, draws=8, **extra):
    scenario = paper(**{"objective.failure": failure})
    spec = dataclasses.replace(scenario.objective, robust=RobustSpec(
        parse_statistic(statistic), draws=draws, seed=4, race=race, **extra))
    return Problem(scenario, budget=1000, spec=spec)


def test_robust_objective_is_the_statistic_over_the_draws():
    problem = robust_problem(race=False)
    evaluation = problem.evaluate(np.array([FMINCON, GA]))
    for row, design in enumerate((FMINCON, GA)):
        result = evaluate(problem.scenario, design, draws=8, seed=4)
        assert evaluation.objective[row] == np.nanmax(result.settling_time)
        assert evaluation.metrics["settling_time_mean"][row] == pytest.approx(
            np.nanmean(result.settling_time))
        assert evaluation.metrics["draws_simulated"][row] == 8


def test_a_failed_draw_costs_the_penalty_or_violates_the_failure_rate():
    weak = [5.0, 0.0, 1.0, 1.0, 90.0, 20.0]
    penalty = robust_problem(race=False).evaluate(np.array([weak]))
    failures = evaluate(paper(), weak, draws=8, seed=4).failure
    assert any(f is not None for f in failures)
    assert penalty.objective[0] == 1e10 and not penalty.feasible[0]
    constrained = robust_problem(failure="constraint", race=False)
    evaluation = constrained.evaluate(np.array([weak]))
    rate = np.mean([f is not None for f in failures])
    assert evaluation.constraints[0, 0] == pytest.approx(rate)
    assert not evaluation.feasible[0]
    assert "draws failed" in evaluation.failure[0]


def test_racing_keeps_every_competitive_candidate_exact():
    raced, full = robust_problem(race=True, draws=24), robust_problem(race=False, draws=24)
    first = np.array([FMINCON])
    raced.evaluate(first)
    full.evaluate(first)
    incumbent = raced.best.objective
    rng = np.random.default_rng(0)
    batch = np.vstack([GA, rng.uniform(raced.lower, raced.upper, (6, 6)), FMINCON])
    fast, slow = raced.evaluate(batch), full.evaluate(batch)
    better = slow.objective < incumbent
    np.testing.assert_array_equal(fast.objective[better], slow.objective[better])
    assert np.all(fast.objective[~better] >= incumbent)
    assert raced.robust.skipped > 0
    assert raced.robust.simulated + raced.robust.skipped == full.robust.simulated


def test_robust_optimisation_records_per_candidate_statistics(tmp_path):
    from formation.studies.optimisation_run import run_study

    problem = robust_problem(draws=4)
    result, problem = run_study(problem.scenario, "random-search", {"batch": 10}, 20, 0,
                                tmp_path / "run", spec=problem.spec)
    header = (tmp_path / "run" / "evaluations.csv").read_text().splitlines()[0].split(",")
    assert {"settling_time_worst", "failure_rate", "draws_simulated"} <= set(header)
    run = json.loads((tmp_path / "run" / "run.json").read_text())
    assert run["objective"]["robust"]["statistic"] == "worst"
    best = formation.load_scenario(tmp_path / "run" / "best.yaml")
    again = evaluate(best, None, draws=4, seed=4)
    assert np.nanmax(again.settling_time) == result.best_objective


def test_designs_of_the_wrong_type_are_refused_by_the_api():
    from formation.errors import DesignError

    scenario = paper()
    for bad in (["1"] * 6, [1j] * 6, [True] * 6, [[1.0, 2.0], [3.0]], np.zeros((0, 6))):
        with pytest.raises(DesignError):
            formation.simulate(scenario, bad)
    with pytest.raises(TypeError, match="design: expected real numbers"):
        formation.simulate(scenario, ["1"] * 6)
    with pytest.raises(TypeError, match="record: expected True or False"):
        formation.simulate(scenario, record="yes")


def test_validation_draws_come_from_a_stream_of_their_own():
    uncertainty = paper().uncertainty
    pool = uncertainty.sample(16, seed=1, stream=1)
    assert pool == uncertainty.sample(16, seed=1, stream=1)
    ordinary = [json.dumps(d[NOISE]) for s in (0, 1, 2, 99) for d in uncertainty.sample(64, seed=s)]
    assert not {json.dumps(d[NOISE]) for d in pool} & set(ordinary)
    explicit = paper(uncertainty={"samples": [{NOISE: [0.0] * 8}]}).uncertainty
    with pytest.raises(ScenarioError, match="validation pool"):
        explicit.sample(1, stream=1)


def test_extra_draws_join_the_training_draws():
    extra = tuple(paper().uncertainty.sample(3, seed=1, stream=1))
    problem = robust_problem(race=False, draws=4, extra_draws=extra)
    assert problem.robust.count == 7
    assert problem.robust.draw_values[4:] == [dict(d) for d in extra]
    assert problem.spec.robust.as_dict()["extra_draws"] == [dict(d) for d in extra]
    assert "extra_draws" not in robust_problem(draws=4).spec.robust.as_dict()
    evaluation = problem.evaluate(np.array([FMINCON]))
    worst = np.nanmax(evaluate(paper(), FMINCON, draws=4, seed=4).settling_time)
    from formation.robust.objective import RobustEvaluator
    alone = RobustEvaluator(problem.scenario, problem.spec, draw_values=list(extra))
    assert evaluation.objective[0] == max(worst, np.nanmax(alone.inspect(np.array(FMINCON)).values))


def test_hardest_failures_come_first_and_the_validated_round_is_chosen():
    from formation.robust.objective import DrawCheck
    from formation.studies.optimize import _choose_round

    check = DrawCheck(np.array([True, False, True, True]), np.array([np.nan, 30.0, np.nan, np.nan]),
                      np.array([0.1, 0.0, 0.4, 0.1]))
    assert check.hardest_failures(2) == [2, 0] and check.failures == 3 and check.worst() == 30.0
    rounds = [{"feasible": True, "validation_failures": 2, "validation_worst": 31.0},
              {"feasible": True, "validation_failures": 0, "validation_worst": 33.4},
              {"feasible": False, "validation_failures": 0, "validation_worst": 30.0},
              {"feasible": True, "validation_failures": 0, "validation_worst": 33.1}]
    assert _choose_round(rounds) == 3
    assert _choose_round(rounds[:1] + rounds[2:3]) == 0


WEAK = [5.0, 0.0, 1.0, 1.0, 90.0, 20.0]


def test_a_validated_study_adds_the_failed_validation_draws(tmp_path):
    from formation.robust.evaluation import Validation
    from formation.robust.objective import RobustEvaluator

    start = paper(**{"objective.failure": "constraint",
                     **{f"design[{i}].initial": v for i, v in enumerate(WEAK)}})
    study = formation.optimize(start, "nelder-mead", budget=1, robust="worst", draws=4,
                               validate=Validation(32, rounds=3, add=2), out=tmp_path / "v")
    rounds = study.summary["validation"]["rounds"]
    pool = start.uncertainty.sample(32, 1, stream=1)
    spec = dataclasses.replace(start.objective, robust=RobustSpec(draws=4, seed=1))
    failed = RobustEvaluator(start, spec, draw_values=pool).inspect(np.array(WEAK)).failed
    assert failed.sum() > 4
    assert [r["training_draws"] for r in rounds] == [4, 6, 8]
    added = [k for r in rounds for k in r["added_draws"]]
    assert len(set(added)) == 6 and all(failed[k] for k in added)
    assert [r["validation_failures"] for r in rounds] == [int(failed.sum())] * 3
    assert not rounds[1]["feasible"]  # the added draws fail in training now
    assert not study.summary["validation"]["passed"]
    run = json.loads((tmp_path / "v" / "round-2" / "run.json").read_text())
    assert len(run["objective"]["robust"]["extra_draws"]) == 4
    best = formation.load_scenario(tmp_path / "v" / "best.yaml")
    np.testing.assert_array_equal(best.design.initial, study.best_design)
    with pytest.raises(RobustError, match="--validate: only with --robust"):
        formation.optimize(start, "nelder-mead", budget=1, validate=8)
    with pytest.raises(RobustError, match="--validate-add: expected an integer"):
        Validation(8, add=0)
