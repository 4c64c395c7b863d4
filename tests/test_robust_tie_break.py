"""A tie-break statistic for robust objectives (``--tie-break mean``)."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest

import formation
from cli_runner import assert_refused, run
from formation.studies.problem import Problem
from formation.scenario.robust_spec import TIE_WEIGHT, RobustSpec, Statistic, parse_statistic, tie_broken
from formation.robust.evaluation import evaluate

FMINCON = [24.0777, 0.0021, 66.2946, 16.8299, 22.0434, 50.8013]
GA = [91.9202, 1.5019, 82.4238, 14.4036, 34.2422, 409.6430]


def robust_problem(race=True, draws=8, tie_break="mean", seed=4, failure="penalty"):
    scenario = formation.load_scenario("paper", overrides={"objective.failure": failure})
    spec = dataclasses.replace(scenario.objective, robust=RobustSpec(
        parse_statistic("worst"), draws=draws, seed=seed, race=race,
        tie_break=None if tie_break is None else parse_statistic(tie_break)))
    return Problem(scenario, budget=1000, spec=spec)


def test_tie_break_orders_equal_worst_cases_and_never_reverses_a_step():
    worst = np.array([33.0, 33.0, 33.1, 33.1, np.nan])
    mean = np.array([32.0, 32.5, 20.0, 33.1, 30.0])
    objective = tie_broken(worst, mean)
    assert objective[0] < objective[1] < objective[2]       # ties by the mean, then the worst
    assert objective[3] == worst[3]                          # nothing to break
    assert np.isnan(objective[4])
    assert np.all(np.abs(objective[:4] - worst[:4]) < TIE_WEIGHT)
    # a mean a billion seconds away moves it by the weight at most
    assert 33.0 - TIE_WEIGHT <= tie_broken(np.array([33.0]), np.array([-1e9]))[0] < 33.0


@pytest.mark.parametrize("failure", ["penalty", "constraint"])
def test_tie_broken_objective_is_the_worst_moved_by_the_mean(failure):
    problem = robust_problem(race=False, failure=failure)
    evaluation = problem.evaluate(np.array([FMINCON, GA]))
    for row, design in enumerate((FMINCON, GA)):
        result = evaluate(problem.scenario, design, draws=8, seed=4)
        worst, mean = np.nanmax(result.settling_time), np.nanmean(result.settling_time)
        assert evaluation.objective[row] == tie_broken(np.array([worst]), np.array([mean]))[0]
        assert worst - TIE_WEIGHT < evaluation.objective[row] < worst
        assert evaluation.metrics["settling_time_worst"][row] == worst


def test_racing_with_a_tie_break_simulates_ties_on_every_draw():
    # fmincon fails on none of these draws (README: none of 256 of seed 99)
    raced = robust_problem(race=True, draws=24, seed=99)
    full = robust_problem(race=False, draws=24, seed=99)
    first = np.array([FMINCON])
    raced.evaluate(first)
    incumbent_worst = full.evaluate(first).metrics["settling_time_worst"][0]
    incumbent = raced.best.objective
    assert raced.best.feasible and incumbent < incumbent_worst
    rng = np.random.default_rng(0)
    # the incumbent's design again ties its worst case exactly: racing must not cut it
    batch = np.vstack([GA, rng.uniform(raced.lower, raced.upper, (6, 6)), FMINCON])
    fast, slow = raced.evaluate(batch), full.evaluate(batch)
    contender = slow.metrics["settling_time_worst"] <= incumbent_worst
    assert contender[-1]
    np.testing.assert_array_equal(fast.objective[contender], slow.objective[contender])
    assert fast.metrics["draws_simulated"][-1] == 24
    assert np.all(fast.objective[~contender] >= incumbent)
    assert raced.robust.skipped > 0


def test_tie_break_is_part_of_the_run_identity():
    plain = RobustSpec()
    assert "tie_break" not in plain.as_dict()      # earlier run directories stay resumable
    assert RobustSpec(tie_break=Statistic("mean")).as_dict()["tie_break"] == "mean"


def test_tie_break_options_are_checked_at_the_boundary(tmp_path):
    bad = tmp_path / "bad.yaml"
    tree = formation.load_scenario("paper").tree
    tree.setdefault("objective", {})["robust"] = {"statistic": "worst", "tie_break": "average"}
    bad.write_text(json.dumps(tree))
    tree["objective"]["robust"]["tie_break"] = "mean"
    clash = tmp_path / "clash.yaml"
    clash.write_text(json.dumps(tree))
    cases = [
        (("optimize", str(clash), "--robust", "mean"),
         "--tie-break: mean is the robust statistic itself"),
        (("optimize", "paper", "--tie-break", "mean"), "--tie-break: only with --robust"),
        (("optimize", "paper", "--robust", "worst", "--tie-break", "worst"),
         "--tie-break: expected a statistic other than the objective's (worst)"),
        (("optimize", "paper", "--robust", "worst", "--tie-break", "cvar:3"), "--tie-break"),
        (("optimize", str(bad)), "objective.robust.tie_break"),
    ]
    for args, message in cases:
        assert_refused(args, message)


def test_optimize_reports_and_resumes_only_the_same_tie_break(tmp_path):
    args = ("optimize", "paper", "--method", "random-search", "--option", "batch=10",
            "--budget", "20", "--robust", "worst", "--draws", "4", "--out", str(tmp_path / "r"))
    code, out, _ = run(*args, "--tie-break", "mean")
    assert code == 0 and "(ties broken by the mean)" in out
    code, out, _ = run(*args, "--tie-break", "mean", "--json")
    assert code == 0 and json.loads(out)["robust"]["tie_break"] == "mean"
    code, _, err = run(*args)
    assert code == 2 and "different run" in err


def test_tie_break_from_python():
    scenario = formation.load_scenario("paper")
    with pytest.raises(formation.FormationError, match="--tie-break: only with --robust"):
        formation.optimize(scenario, method="random-search", budget=4, tie_break="mean")
    study = formation.optimize(scenario, method="random-search", budget=10,
                               options={"batch": 5}, robust="worst", draws=2, tie_break="mean")
    assert study.summary["robust"]["tie_break"] == "mean"


def test_pareto_refuses_a_tie_break():
    code, _, err = run("pareto", "paper", "--objectives", "settling_time,obstacle_clearance",
                       "--budget", "10", "--robust", "worst", "--tie-break", "mean")
    assert code == 2 and err.count("\n") == 1
    assert "--tie-break: only for optimize and compare" in err


def test_a_scenario_section_with_a_tie_break_runs_as_the_options_do(tmp_path):
    tree = formation.load_scenario("paper").tree
    tree.setdefault("objective", {})["robust"] = {"statistic": "worst", "draws": 4,
                                                  "tie_break": "mean"}
    path = tmp_path / "robust.yaml"
    path.write_text(json.dumps(tree))
    common = ("--method", "random-search", "--option", "batch=5", "--budget", "10", "--json")
    code, out, err = run("optimize", str(path), *common)
    assert code == 0, err
    from_section = json.loads(out)
    code, out, _ = run("optimize", "paper", *common, "--robust", "worst", "--draws", "4",
                       "--tie-break", "mean")
    assert code == 0
    from_options = json.loads(out)
    assert from_section["robust"]["tie_break"] == "mean"
    assert from_section["best_objective"] == from_options["best_objective"]
    assert from_section["best_design"] == from_options["best_design"]
    code, out, _ = run("optimize", str(path), *common, "--tie-break", "none")
    assert code == 0 and "tie_break" not in json.loads(out)["robust"]


def test_tie_break_none_without_robust_changes_nothing():
    common = ("optimize", "paper", "--method", "random-search", "--option", "batch=5",
              "--budget", "5", "--json")
    code, out, _ = run(*common, "--tie-break", "none")
    assert code == 0
    code, plain, _ = run(*common)
    assert json.loads(out)["best_objective"] == json.loads(plain)["best_objective"]
