"""Run directories: every evaluation recorded, best.yaml re-simulates, interrupted runs resume."""

import csv

import numpy as np
import pytest

import formation
from formation.studies.optimisation_run import StudyError, run_study


@pytest.fixture(scope="module")
def capped():
    return formation.load_scenario("paper", overrides={"objective.cap": 60.0})


def test_run_directory_records_every_evaluation(tmp_path, capped):
    result, problem = run_study(capped, "random-search", {"batch": 4}, 10, 0, tmp_path)
    with open(tmp_path / "evaluations.csv", newline="") as stream:
        rows = list(csv.DictReader(stream))
    assert len(rows) == 10 == result.evaluations
    assert {"x1", "x6", "objective", "feasible", "failure", "wall_time"} <= set(rows[0])
    best = min(rows, key=lambda r: (r["feasible"] != "1", float(r["objective"])))
    assert float(best["objective"]) == result.best_objective
    assert [float(best[n]) for n in capped.design.names] == list(result.best_design)


def test_best_yaml_resimulates_to_the_reported_objective(tmp_path, capped):
    result, _ = run_study(capped, "random-search", {"batch": 4}, 8, 1, tmp_path)
    again = formation.load_scenario(tmp_path / "best.yaml")
    assert np.array_equal(again.design.initial, result.best_design)
    from formation.studies.problem import Problem

    assert Problem(again, budget=1).evaluate(again.design.initial).objective[0] == result.best_objective
    simulated = formation.simulate(again)  # the cap belongs to the problem, not to simulate
    if result.best_objective < 60.0:
        assert simulated.settling_time[0] == result.best_objective


def test_interrupted_run_resumes_from_its_records(tmp_path, capped, monkeypatch):
    full, _ = run_study(capped, "ga", {"pop_size": 6}, 18, 4, tmp_path / "full")
    part = tmp_path / "part"
    run_study(capped, "ga", {"pop_size": 6}, 18, 4, part)
    lines = (part / "evaluations.csv").read_text().splitlines()
    (part / "evaluations.csv").write_text("\n".join(lines[:8]) + "\n" + lines[8][:10])  # cut mid-row
    calls = []
    import formation.studies.problem as problem_module
    real = problem_module.simulate
    monkeypatch.setattr(problem_module, "simulate", lambda s, d, **k: calls.append(len(d)) or real(s, d, **k))
    resumed, _ = run_study(capped, "ga", {"pop_size": 6}, 18, 4, part)
    assert sum(calls) == 18 - 7, "only the evaluations not on record are simulated again"
    assert np.array_equal(resumed.history, full.history)
    assert len((part / "evaluations.csv").read_text().splitlines()) == 19


def test_a_directory_of_another_run_is_refused(tmp_path, capped):
    run_study(capped, "random-search", {"batch": 4}, 4, 0, tmp_path)
    with pytest.raises(StudyError, match="different run"):
        run_study(capped, "random-search", {"batch": 4}, 4, 1, tmp_path)
