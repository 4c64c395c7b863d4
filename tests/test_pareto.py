"""Multi-objective studies: a true non-dominated front, reproducible, re-simulating exactly."""

import json

import numpy as np
import pytest
from click.testing import CliRunner

import formation
from formation.cli.main import formation as cli
from formation.cli.main import main
from formation.studies.pareto.dominance import knee_point, non_dominated
from formation.studies.pareto.front import ParetoError, resolve_objectives, run_pareto

OBJECTIVES = ["settling_time", "min_obstacle_distance"]


@pytest.fixture(scope="module")
def capped():
    return formation.load_scenario("paper", overrides={"objective.cap": 80.0})


@pytest.fixture(scope="module")
def study(capped):
    return run_pareto(capped, OBJECTIVES, budget=240, seed=5, pop_size=24)


def test_front_is_feasible_and_non_dominated(study):
    front, problem, _ = study
    assert len(front.values) >= 2 and problem.evaluations == 240
    minimised = front.minimised()
    for i, a in enumerate(minimised):
        for j, b in enumerate(minimised):
            if i != j:
                assert not (np.all(b <= a) and np.any(b < a)), f"point {j} dominates point {i}"
    assert np.all(np.diff(front.values[:, 0]) >= 0), "sorted by the first objective"


def test_each_front_point_resimulates_to_its_objectives(capped, study):
    front, _, _ = study
    result = formation.simulate(capped, front.design)
    assert np.all(result.feasible) and np.all(result.settled)
    assert np.array_equal(result.settling_time, front.values[:, 0])
    assert np.array_equal(result.min_obstacle_distance, front.values[:, 1])


def test_same_seed_same_front(capped, study):
    again, _, _ = run_pareto(capped, OBJECTIVES, budget=240, seed=5, pop_size=24)
    assert np.array_equal(again.design, study[0].design)
    assert again.hypervolume == study[0].hypervolume


def test_hypervolume_never_decreases(study):
    hv = np.array(study[0].hypervolume)
    assert len(hv) >= 2 and np.all(np.diff(hv) >= -1e-9)


def test_non_dominated_and_knee_on_a_known_set():
    points = np.array([[1.0, 5.0], [2.0, 2.0], [5.0, 1.0], [3.0, 3.0], [2.0, 2.0]])
    assert list(non_dominated(points)) == [0, 1, 2]
    assert knee_point(points[[0, 1, 2]]) == 1


def test_unknown_or_single_objectives_are_refused(capped):
    with pytest.raises(ParetoError, match="did you mean"):
        resolve_objectives(capped, ["settling_time", "obstacle_clearence"])
    with pytest.raises(ParetoError, match="at least two"):
        resolve_objectives(capped, ["settling_time", "settling_time"])
    assert resolve_objectives(capped, ["settling_time", "obstacle_clearance"]) == OBJECTIVES


def test_cli_writes_the_study_and_prints_json(tmp_path):
    out = tmp_path / "front"
    result = CliRunner().invoke(cli, ["pareto", "paper", "--objectives", "settling_time,obstacle_clearance",
                                      "--budget", "120", "--pop-size", "20", "--seed", "1",
                                      "--set", "objective.cap=80", "--constraint", "agent_distance>=2.05",
                                      "--out", str(out), "--json"])
    assert result.exit_code == 0, result.output
    report = json.loads(result.output)
    assert {"front", "hypervolume", "knee"} <= set(report)
    assert all(set(p) == {"design", "objectives"} for p in report["front"])
    for name in ("front.csv", "front.png", "hypervolume.csv", "pareto.json", "front-000.yaml"):
        assert (out / name).exists(), name
    point = formation.load_scenario(out / "front-000.yaml")
    simulated = formation.simulate(point)
    assert simulated.settling_time[0] == report["front"][0]["objectives"]["settling_time"]
    assert simulated.min_agent_distance[0] >= 2.05


# -- the front's ends: start designs, extreme searches, several seeds ------------------------

def test_every_phase_joins_the_record_and_the_front_reaches_the_fastest_feasible_point(capped, study):
    front, problem, record = study
    assert sum(len(b) for b in record.batches) == problem.evaluations == 240
    points = record.feasible_minimised()
    assert front.values[0, 0] == points[:, 0].min(), "the fastest feasible design ends the front"
    assert front.values[-1, 1] == -points[:, 1].min(), "so does the one with the most clearance"
    assert front.checkpoints[-1] == 240 and len(front.checkpoints) == len(front.hypervolume)


def test_the_start_designs_are_evaluated_first(capped):
    given = np.array([[30.0, 10.0, 60.0, 15.0, 25.0, 60.0], [50.0, 5.0, 70.0, 12.0, 20.0, 45.0]])
    _, _, record = run_pareto(capped, OBJECTIVES, budget=60, seed=2, pop_size=12, initial=given)
    first = record.batches[0].design
    references = np.array([r["design"] for r in capped.references] + [capped.design.initial])
    for row in [*given, *references]:
        assert np.any(np.all(first == row, axis=1)), row


def test_an_extreme_search_gets_its_share_of_the_budget(capped):
    from formation.studies.pareto.extremes import ExtremeSearch

    _, problem, record = run_pareto(capped, OBJECTIVES, budget=200, seed=3, pop_size=12,
                                    extremes=ExtremeSearch("random-search", (0.25, 0.1)))
    starts = len(record.batches[0])
    assert record.counts[:3] == [starts, starts + 50, starts + 70]
    assert problem.evaluations == 200
    assert ExtremeSearch().shares(3) == [0.25, 0.05, 0.05]
    assert ExtremeSearch(share=(0.4,)).shares(2) == [0.2, 0.2]


def test_seeds_share_one_reference_point(capped):
    from formation.studies.pareto.dominance import hypervolume
    from formation.studies.pareto.seeds import run_pareto_seeds

    spread, records = run_pareto_seeds(capped, OBJECTIVES, budget=100, seeds=[0, 1], pop_size=12)
    summary = spread.summary()
    assert summary["seeds"] == [0, 1] and [row["seed"] for row in summary["per_seed"]] == [0, 1]
    assert set(summary["spread"]["ends"]) == set(OBJECTIVES)
    assert set(summary["spread"]["hypervolume"]) == {"median", "min", "max"}
    reference = np.array(summary["reference_point"])
    for front, record, row in zip(spread.fronts, records, summary["per_seed"]):
        assert np.array_equal(front.reference_in_own_sense(), reference)
        points = record.feasible_minimised()
        shared = np.array([reference[0], -reference[1]])
        assert np.all(points < shared), "the shared reference is worse than every seed's points"
        assert row["hypervolume"] == pytest.approx(hypervolume(points, shared))
        assert row["ends"]["settling_time"] == front.values[:, 0].min()
    hvs = [row["hypervolume"] for row in summary["per_seed"]]
    assert summary["spread"]["hypervolume"] == {"median": np.median(hvs), "min": min(hvs), "max": max(hvs)}
    union = spread.union
    assert summary["union"]["ends"]["settling_time"] == min(f.values[:, 0].min() for f in spread.fronts)
    assert len(non_dominated(union.minimised())) == len(union.values)


def test_cli_seeds_writes_each_seed_and_the_union(tmp_path):
    out = tmp_path / "seeds"
    result = CliRunner().invoke(cli, ["pareto", "paper", "--budget", "80", "--pop-size", "10", "--seeds", "2",
                                      "--seed", "4", "--set", "objective.cap=80", "--out", str(out)])
    assert result.exit_code == 0, result.output
    assert "median" in result.output and "hypervolume reference point" in result.output
    summary = json.loads((out / "summary.json").read_text())
    assert summary["seeds"] == [4, 5]
    for seed in (4, 5):
        for name in ("front.csv", "evaluations.csv", "hypervolume.csv", "run.json", "pareto.json"):
            assert (out / f"seed-{seed}" / name).exists(), (seed, name)
        assert json.loads((out / f"seed-{seed}" / "pareto.json").read_text())["reference_point"] == \
            summary["reference_point"]
    assert (out / "front.csv").exists() and (out / "front-000.yaml").exists()


def test_cli_init_from_starts_from_an_earlier_front(tmp_path):
    first, second = tmp_path / "first", tmp_path / "second"
    common = ["pareto", "paper", "--budget", "60", "--pop-size", "10", "--set", "objective.cap=80"]
    assert CliRunner().invoke(cli, [*common, "--out", str(first)]).exit_code == 0
    result = CliRunner().invoke(cli, [*common, "--seed", "7", "--init-from", str(first),
                                      "--out", str(second)])
    assert result.exit_code == 0, result.output
    earlier = np.loadtxt(first / "front.csv", delimiter=",", skiprows=1, usecols=range(1, 7), ndmin=2)
    evaluated = np.loadtxt(second / "evaluations.csv", delimiter=",", skiprows=1, usecols=range(1, 7),
                           ndmin=2)
    assert len(earlier) >= 1
    for row in earlier:
        assert np.any(np.all(evaluated == row, axis=1)), row


@pytest.mark.parametrize("arguments, message", [
    (["--reference-point", "100"], "--reference-point: expected 2 numbers"),
    (["--log", "obstacle_clearance"], "--log: expected objectives to minimise"),
    (["--extremes", "cmaez"], "cmaez"),
    (["--extreme-share", "0.6,0.5"], "--extreme-share: expected one number or 2"),
    (["--seed", str(2**32 - 1), "--seeds", "2"], "--seeds: expected SEED + K - 1"),
    (["--refine-share", "1"], "--refine-share: expected a number >= 0 and < 1"),
    (["--refine-share", "0.8"], "--refine-share: expected the refinement and the extreme searches"),
])
def test_cli_refuses_bad_study_options(arguments, message, capsys):
    code = main(["pareto", "paper", "--budget", "20", *arguments])
    assert_one_line_error(code, capsys.readouterr().err, message)


def test_cli_init_from_a_directory_without_designs(tmp_path, capsys):
    code = main(["pareto", "paper", "--budget", "20", "--init-from", str(tmp_path)])
    assert_one_line_error(code, capsys.readouterr().err, "--init-from: expected a run directory")


def assert_one_line_error(code: int, err: str, fragment: str) -> None:
    lines = err.strip().splitlines()
    assert code == 2 and len(lines) == 1 and lines[0].startswith("formation: error: "), err
    assert fragment in lines[0], err


def test_robust_front_is_feasible_over_every_draw(paper):
    import dataclasses

    from formation.scenario.robust_spec import RobustSpec, Statistic
    from formation.robust.evaluation import evaluate

    spec = dataclasses.replace(paper.objective, robust=RobustSpec(Statistic("worst"), draws=4, seed=3))
    front, problem, record = run_pareto(paper, OBJECTIVES, budget=40, seed=1, pop_size=10, spec=spec)
    assert problem.spec.robust.race is False and problem.robust.skipped == 0
    assert "failure_rate" in record.batches[0].metrics
    assert len(front.values) >= 1
    for design, values in zip(front.design, front.values):
        over_draws = evaluate(paper, design, draws=4, seed=3)
        assert all(f is None for f in over_draws.failure), over_draws.failure
        assert values[0] == over_draws.settling_time.max(), "worst settling time over the draws"
        assert values[1] == over_draws.metrics["min_obstacle_distance"].min()


def test_cli_robust_pareto(tmp_path):
    result = CliRunner().invoke(cli, ["pareto", "paper", "--budget", "40", "--pop-size", "8",
                                      "--set", "objective.cap=80", "--robust", "worst", "--draws", "3",
                                      "--json"])
    assert result.exit_code == 0, result.output
    report = json.loads(result.output)
    assert report["evaluations"] == 40 and len(report["front"]) >= 1


# -- the refinement: the last share of the budget, local steps from the front ------------------

class _Record:
    """A stand-in for StudyRecord: designs, minimised objectives, feasibility."""

    def __init__(self, design, minimised, feasible):
        self.arrays = (np.asarray(design, float), np.asarray(minimised, float), np.asarray(feasible, bool),
                       np.zeros((len(design), 0)))

    def stacked(self):
        return self.arrays


def test_front_designs_spread_along_the_front_and_keep_its_ends():
    from formation.studies.pareto.refine import front_designs

    design = np.arange(7, dtype=float)[:, None]
    minimised = np.array([[6, 0], [5, 1], [4, 2], [3, 3], [2, 4], [1, 5], [9, 9]], dtype=float)
    feasible = [True] * 6 + [False]
    picked = front_designs(_Record(design, minimised, feasible), 3)[:, 0]
    assert list(picked) == [5.0, 3.0, 0.0], "evenly along the first objective, both ends kept"
    again = front_designs(_Record(design[:2], minimised[:2], [True, True]), 5)[:, 0]
    assert sorted(set(again)) == [0.0, 1.0] and len(again) == 5, "a short front repeats its designs"
    assert len(front_designs(_Record(design[:1], minimised[:1], [False]), 4)) == 0


def test_the_refinement_spends_the_last_share_of_the_budget_near_the_front(capped):
    from formation.studies.pareto.extremes import ExtremeSearch
    from formation.studies.pareto.refine import Refinement

    largest = 0.01
    _, problem, record = run_pareto(capped, OBJECTIVES, budget=200, seed=3, pop_size=12,
                                    extremes=ExtremeSearch("random-search", (0.1, 0.05)),
                                    refinement=Refinement(0.3, steps=(1e-3, largest)))
    assert problem.evaluations == 200 and 140 in record.counts, "NSGA stops where the refinement starts"
    assert record.counts[-6:] == [140, 152, 164, 176, 188, 200], "one batch of pop_size per round"
    design, _, feasible, _ = record.stacked()
    span = problem.upper - problem.lower
    for i in range(140, 200):
        earlier = design[:i][feasible[:i]]
        nearest = np.min(np.max(np.abs(earlier - design[i]) / span, axis=1))
        assert nearest <= 6 * largest, f"evaluation {i} is {nearest:.3f} of the range from every earlier design"


def test_the_refinement_is_part_of_the_study_identity():
    from formation.studies.pareto.refine import Refinement
    from formation.studies.pareto.seeds import plain_options

    assert plain_options({"refinement": Refinement(0.15)})["refinement"] == {"share": 0.15,
                                                                            "steps": [1e-3, 5e-2]}
    assert "refinement" not in plain_options({"refinement": Refinement(0.0)}), "no refinement: as before"


def test_refinement_shares_are_checked():
    from formation.studies.pareto.refine import Refinement, RefinementError, check_shares

    with pytest.raises(RefinementError, match="--refine-share: expected a number >= 0 and < 1"):
        Refinement(1.0)
    with pytest.raises(RefinementError, match="less than the whole budget"):
        check_shares(Refinement(0.7), [0.25, 0.05])
    check_shares(Refinement(0.6), [0.25, 0.05])
    assert Refinement().evaluations(10_000) == 1500

