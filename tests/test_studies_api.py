"""The Python study API gives exactly what the command line writes."""

from __future__ import annotations

import json

import numpy as np
import pytest

import formation
from cli_runner import run


def without_wall_time(summary: dict) -> dict:
    return {k: v for k, v in summary.items() if k != "wall_time"}


def test_optimize_from_python_equals_the_cli(tmp_path):
    scenario = formation.load_scenario("paper")
    study = formation.optimize(scenario, method="ga", budget=60, seed=3,
                               options={"pop_size": 20}, out=tmp_path / "py")
    code, out, _ = run("optimize", "paper", "--method", "ga", "--budget", "60", "--seed", "3",
                    "--option", "pop_size=20", "--out", str(tmp_path / "cli"), "--json")
    assert code == 0
    cli = json.loads(out)
    assert without_wall_time(cli) == json.loads(json.dumps(without_wall_time(study.summary)))
    record = formation.open_run(tmp_path / "cli")
    assert record.kind == "optimize"
    np.testing.assert_array_equal(record.best_design, study.best_design)
    best_row = np.nanargmin(np.where(record.evaluations["feasible"] == 1,
                                     record.evaluations["objective"], np.inf))
    assert record.evaluations["objective"][best_row] == study.best_objective
    assert len(record.evaluations["objective"]) == 60
    assert formation.simulate(record.best, None).settling_time[0] == study.best_objective
    assert record.scenario.name == "paper" and record.figures


def test_robust_optimize_from_python_equals_the_cli():
    scenario = formation.load_scenario("paper")
    study = formation.optimize(scenario, method="random-search", budget=10,
                               options={"batch": 5}, robust="worst", draws=3)
    code, out, _ = run("optimize", "paper", "--method", "random-search", "--budget", "10",
                    "--option", "batch=5", "--robust", "worst", "--draws", "3", "--json")
    assert code == 0
    assert json.loads(out)["best_objective"] == study.best_objective
    assert study.summary["robust"]["draws"] == 3


def test_compare_from_python_equals_the_cli():
    scenario = formation.load_scenario("paper")
    table = formation.compare(scenario, ["random-search", "ga"], budget=30, seeds=2)
    code, out, _ = run("compare", "paper", "--methods", "random-search,ga", "--budget", "30",
                    "--seeds", "2", "--json")
    assert code == 0
    cli = json.loads(out)
    for ours, theirs in zip(table["methods"], cli["methods"]):
        assert ours["per_seed"] == theirs["per_seed"]
        assert ours["best_design"] == theirs["best_design"]
    assert set(table["histories"]) == {"random-search", "ga"}


def test_pareto_from_python_equals_the_cli(tmp_path):
    scenario = formation.load_scenario("paper")
    ours = formation.pareto(scenario, ["settling_time", "obstacle_clearance"], budget=120,
                            seed=1, pop_size=20, constraints=["final_leader_distance<=30"],
                            out=tmp_path / "py")
    code, out, _ = run("pareto", "paper", "--objectives", "settling_time,obstacle_clearance",
                    "--budget", "120", "--seed", "1", "--pop-size", "20", "--constraint",
                    "final_leader_distance<=30", "--out", str(tmp_path / "cli"), "--json")
    assert code == 0
    cli = json.loads(out)
    assert cli == json.loads(json.dumps(ours))
    assert ours["objectives"] == ["settling_time", "min_obstacle_distance"]
    record = formation.open_run(tmp_path / "cli")
    assert record.kind == "pareto"
    assert record.result == cli
    rows = np.column_stack([record.evaluations[name] for name in scenario.design.names])
    assert 100 <= len(rows) <= 120 and len({tuple(r) for r in rows}) == len(rows)  # repeats once


def test_analyze_from_python_equals_the_cli(tmp_path):
    scenario = formation.load_scenario("paper")
    fmincon = [24.0777, 0.0021, 66.2946, 16.8299, 22.0434, 50.8013]
    analysis = formation.analyze(scenario, fmincon, settling=False)
    code, out, _ = run("analyze", "paper", "--design", ",".join(map(str, fmincon)), "--no-settling",
                    "--json")
    assert code == 0
    from formation.output import to_json

    assert json.loads(out) == json.loads(to_json(analysis.document))   # strict JSON: nan -> null
    written = formation.analyze(scenario, fmincon, settling=False, out=tmp_path / "a")
    assert formation.open_run(tmp_path / "a").result == json.loads(to_json(written.document))


def test_compare_and_pareto_return_documented_result_objects(tmp_path):
    """Issue 27: one API. compare and pareto return result objects (still the dicts their JSON
    is) with attribute access, the run directory and plain-data / table views."""
    scenario = formation.load_scenario("paper", overrides={"time.horizon": 60.0})
    result = formation.compare(scenario, ["random-search"], budget=4, seeds=1,
                               out=tmp_path / "compare", options={"random-search": {"batch": 4}})
    assert isinstance(result, formation.CompareResult) and isinstance(result, dict)
    assert result.methods is result["methods"] and result.out == tmp_path / "compare"
    plain = result.to_dict()
    assert "histories" not in plain and plain["methods"][0]["method"] == "random-search"
    assert json.loads((tmp_path / "compare" / "compare.json").read_text()) == plain
    with pytest.raises(AttributeError, match="CompareResult has no attribute 'nope'; its entries"):
        result.nope
    front = formation.pareto(scenario, ["settling_time", "min_obstacle_distance"], budget=8,
                             pop_size=4, extremes="none")
    assert isinstance(front, formation.ParetoResult) and front.out is None
    rows = front.rows()
    assert len(rows) == len(front.front) and set(rows[0]) >= {"settling_time", "x1", "x6"}
