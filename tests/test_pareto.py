"""Multi-objective studies: a true non-dominated front, reproducible, re-simulating exactly."""

import json

import numpy as np
import pytest
from click.testing import CliRunner

import formation
from formation.cli.main import formation as cli
from formation.pareto import ParetoError, knee_point, non_dominated, resolve_objectives, run_pareto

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
