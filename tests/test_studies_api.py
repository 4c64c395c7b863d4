"""The Python study API gives exactly what the command line writes."""

from __future__ import annotations

import json

import numpy as np
from click.testing import CliRunner

import formation
from formation.cli.main import main


def run(*args: str) -> tuple[int, str]:
    with CliRunner().isolation() as (stdout, stderr, _):
        code = main(list(args))
    assert "Traceback" not in stderr.getvalue().decode()
    return code, stdout.getvalue().decode()


def without_wall_time(summary: dict) -> dict:
    return {k: v for k, v in summary.items() if k != "wall_time"}


def test_optimize_from_python_equals_the_cli(tmp_path):
    scenario = formation.load_scenario("paper")
    study = formation.optimize(scenario, method="ga", budget=60, seed=3,
                               options={"pop_size": 20}, out=tmp_path / "py")
    code, out = run("optimize", "paper", "--method", "ga", "--budget", "60", "--seed", "3",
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
    code, out = run("optimize", "paper", "--method", "random-search", "--budget", "10",
                    "--option", "batch=5", "--robust", "worst", "--draws", "3", "--json")
    assert code == 0
    assert json.loads(out)["best_objective"] == study.best_objective
    assert study.summary["robust"]["draws"] == 3


def test_compare_from_python_equals_the_cli():
    scenario = formation.load_scenario("paper")
    table = formation.compare(scenario, ["random-search", "ga"], budget=30, seeds=2)
    code, out = run("compare", "paper", "--methods", "random-search,ga", "--budget", "30",
                    "--seeds", "2", "--json")
    assert code == 0
    cli = json.loads(out)
    for ours, theirs in zip(table["methods"], cli["methods"]):
        assert ours["per_seed"] == theirs["per_seed"]
        assert ours["best_design"] == theirs["best_design"]
    assert set(table["histories"]) == {"random-search", "ga"}
