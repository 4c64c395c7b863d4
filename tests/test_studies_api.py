"""The Python study API gives exactly what the command line writes."""

from __future__ import annotations

import json

import numpy as np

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
