"""``formation evaluate`` and the robust options of optimize and compare."""

from __future__ import annotations

import csv
import json


import formation
from cli_runner import assert_refused, run

FMINCON = "24.0777,0.0021,66.2946,16.8299,22.0434,50.8013"
GA = "91.9202,1.5019,82.4238,14.4036,34.2422,409.6430"
NOISE = "agents.initial.velocity_noise.values"


def test_evaluate_json_draws_resimulate_with_set():
    code, out, _ = run("evaluate", "paper", "--design", FMINCON, "--draws", "5", "--draw-seed",
                       "99", "--json")
    assert code == 0
    document = json.loads(out)
    assert set(document["summary"]) >= {"mean", "median", "p95", "worst", "cvar", "failure_rate",
                                        "failure_rate_ci"}
    assert len(document["draws"]) == 5
    for draw in document["draws"][:3]:
        value = json.dumps(draw["values"][NOISE])
        code, out, _ = run("simulate", "paper", "--design", FMINCON, "--set", f"{NOISE}={value}",
                           "--json")
        assert code == 0
        assert json.loads(out)["settling_time"] == draw["settling_time"]
    worst = max(d["settling_time"] for d in document["draws"] if d["failure"] is None)
    assert document["summary"]["worst"] == worst


def test_evaluate_out_writes_table_and_histogram(tmp_path):
    code, out, _ = run("evaluate", "paper", "--design", FMINCON, "--design", GA, "--draws", "4",
                       "--out", str(tmp_path / "ev"))
    assert code == 0
    assert "fmincon (Table 1)" in out and "ga (Table 2)" in out
    rows = list(csv.DictReader(open(tmp_path / "ev" / "draws.csv")))
    assert len(rows) == 8 and f"{NOISE}[7]" in rows[0]
    assert (tmp_path / "ev" / "histogram.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    summary = json.loads((tmp_path / "ev" / "summary.json").read_text())
    assert [d["label"] for d in summary["designs"]] == ["fmincon (Table 1)", "ga (Table 2)"]


def test_robust_options_are_checked_at_the_boundary(tmp_path):
    bare = tmp_path / "bare.yaml"
    tree = formation.load_scenario("paper").tree
    tree.pop("uncertainty")
    bare.write_text(json.dumps(tree))
    cases = [
        (("optimize", "paper", "--draws", "8"), "--draws: only with --robust"),
        (("optimize", str(bare), "--robust", "worst"), "declares no uncertainty section"),
        (("optimize", "paper", "--robust", "best"), "--robust: expected worst, mean"),
        (("evaluate", str(bare)), "declares no uncertainty section"),
        (("evaluate", "paper", "--scheduler", "nowhere"), "expected local:N or tcp://HOST:PORT"),
        (("evaluate", "paper", "--metric", "clearnce"), "unknown metric"),
        (("compare", "paper", "--methods", "ga", "--robust", "quantile:2"), "--robust"),
    ]
    for args, message in cases:
        assert_refused(args, message)


def test_robust_optimize_reports_and_resumes(tmp_path):
    args = ("optimize", "paper", "--method", "random-search", "--option", "batch=10",
            "--budget", "20", "--robust", "worst", "--draws", "4", "--out", str(tmp_path / "r"),
            "--json")
    code, out, _ = run(*args)
    assert code == 0
    first = json.loads(out)
    assert first["robust"]["draws"] == 4 and first["robust"]["statistic"] == "worst"
    assert first["robust"]["simulations"] + first["robust"]["skipped_by_racing"] == 20 * 4
    code, out, _ = run(*args)
    assert code == 0 and json.loads(out)["best_objective"] == first["best_objective"]
    code, _, err = run(*args[:-1], "--draw-seed", "5")
    assert code == 2 and "different run" in err


def test_validate_options_are_checked_and_reported(tmp_path):
    cases = [
        (("optimize", "paper", "--validate", "8"), "--validate: only with --robust"),
        (("optimize", "paper", "--robust", "worst", "--validate-rounds", "2"),
         "--validate-rounds: only with --validate N"),
        (("optimize", "paper", "--robust", "worst", "--validate", "0"), "--validate"),
        (("optimize", "paper", "--robust", "worst", "--validate", "8", "--validate-add", "x"),
         "--validate-add"),
    ]
    for args, message in cases:
        assert_refused(args, message)
    code, out, _ = run("optimize", "paper", "--method", "random-search", "--option", "batch=5",
                       "--budget", "5", "--robust", "worst", "--draws", "2", "--validate", "4",
                       "--validate-rounds", "2", "--out", str(tmp_path / "v"))
    assert code == 0
    assert "round 0:" in out and "validation (4 draws)" in out and "validated: round" in out
    assert (tmp_path / "v" / "best.yaml").is_file() and (tmp_path / "v" / "round-0").is_dir()
