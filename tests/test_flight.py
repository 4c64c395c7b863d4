"""formation fly: the engine's controller stepped by RotorPy multirotors (issue 26).

The stepper is the engine (stepped with the scenario's own dynamics it gives ``run``'s
outcome bit for bit); the command refuses bad input in one line; and with a fast
attitude loop and aerodynamics off the flown run converges to the point mass.
"""

from __future__ import annotations

import json
import sys

import numpy as np
import pytest

from formation.engine.numpy_engine import run
from formation.engine.stepper import ControllerStepper, closed_loop
from formation.scenario.loading import load_scenario
from cli_runner import assert_refused
from cli_runner import run as formation

FMINCON = [24.0777, 0.0021, 66.2946, 16.8299, 22.0434, 50.8013]
GA = [91.9202, 1.5019, 82.4238, 14.4036, 34.2422, 409.6430]
SHORT = ("--set", "time.horizon=1.5")
"""15 formation steps: enough to exercise the command, seconds to fly."""


# -- the stepper is the engine ----------------------------------------------------------------

@pytest.mark.parametrize("name", ["paper", "paper-sensible"])
def test_the_stepper_with_the_scenarios_dynamics_is_the_engine(name):
    """Both step orders: every metric, failure, step count and recorded state bit-identical."""
    scenario = load_scenario(name, overrides=["time.horizon=60"])
    batch = scenario.design.as_batch([FMINCON, GA, [20, 30, 50, 20, 30, 50]])
    expected = run(scenario.model, scenario.candidate_params(batch), record=True)
    got = closed_loop(scenario.model, scenario.candidate_params(batch), record=True)
    for metric, values in expected.metrics.items():
        np.testing.assert_array_equal(got.metrics[metric], values, err_msg=metric)
    assert got.failure == expected.failure
    np.testing.assert_array_equal(got.steps, expected.steps)
    np.testing.assert_array_equal(got.partial, expected.partial)
    for mine, theirs in zip(got.traces, expected.traces):
        np.testing.assert_array_equal(mine.positions, theirs.positions)
        np.testing.assert_array_equal(mine.acceleration, theirs.acceleration)
        np.testing.assert_array_equal(mine.mode, theirs.mode)


def test_the_stepper_refuses_a_step_out_of_turn():
    scenario = load_scenario("paper")
    stepper = ControllerStepper(scenario.model, scenario.candidate_params(scenario.design.as_batch(None)))
    positions, velocities = stepper.initial_state
    stepper.command(0, positions, velocities)
    with pytest.raises(ValueError, match="out of turn"):
        stepper.command(2, positions, velocities)


# -- the acceptance: a fast attitude loop converges to the point mass --------------------------

FAST_LOOP = dict(attitude_gain_scale=3.0, inertia_scale=1 / 9, position_gain_scale=3.0)
"""A Hummingbird three times as agile: attitude loop three times faster (kp_att x9, kd_att x3)
with a ninth of the inertia (the same torques, so the motors do not saturate), SE3 position
loop three times faster; RotorPy's motors, 100 Hz (docs/flight.md, "Convergence")."""


def test_a_fast_attitude_loop_without_drag_flies_the_point_mass():
    """fmincon's design on the paper. Measured (docs/flight.md): settling 33.6 s against 34.0 s,
    closest pair 2.1025 against 2.1037 m, clearance 6.049 against 6.123 m, largest distance
    between an agent's flown and point-mass positions at the same step 0.48 m, altitude within
    1 mm. The bounds: settling within 0.5 s, closest pair within 0.01 m, clearance within 0.1 m,
    positions within 0.6 m, altitude within 0.05 m."""
    from formation.flight import FlightSettings, WindSpec, fly

    scenario = load_scenario("paper")
    settings = FlightSettings("hummingbird", WindSpec("none"), aero=False, **FAST_LOOP)
    result = fly(scenario, FMINCON, settings, record=True)
    flown, point_mass = result.row(0), result.row(0)["point_mass"]
    assert flown["feasible"] and flown["settled"]
    assert abs(flown["settling_time"] - point_mass["settling_time"]) <= 0.5
    assert abs(flown["min_agent_distance"] - point_mass["min_agent_distance"]) <= 0.01
    assert abs(flown["min_obstacle_distance"] - point_mass["min_obstacle_distance"]) <= 0.1
    steps = min(len(result.flown.traces[0].time), len(result.point_mass.traces[0].time))
    gap = np.linalg.norm(result.flown.traces[0].positions[:steps]
                         - result.point_mass.traces[0].positions[:steps], axis=-1)
    assert gap.max() <= 0.6
    assert result.peak_altitude_error[0] <= 0.05


# -- the command ------------------------------------------------------------------------------

def test_fly_json_has_the_keys_and_point_mass_of_simulate():
    code, out, _ = formation("fly", "paper", "--design", ",".join(map(str, FMINCON)), *SHORT,
                             "--vehicle", "crazyflie", "--wind", "constant:2,0,0", "--json")
    assert code == 0
    flown = json.loads(out)
    code, out, _ = formation("simulate", "paper", "--design", ",".join(map(str, FMINCON)), *SHORT,
                             "--json")
    assert code == 0
    simulated = json.loads(out)
    assert set(flown) == set(simulated) | {"point_mass", "flight"}
    assert flown["point_mass"] == {k: v for k, v in simulated.items() if k != "scenario"}
    assert flown["flight"]["vehicle"] == "crazyflie" and flown["flight"]["wind"] == "constant:2,0,0"
    assert flown["steps"] == simulated["steps"] == 15


def test_fly_out_writes_a_run_directory_report_reads(tmp_path):
    from formation.cli.run_files import RUN_FILES

    out = tmp_path / "fly"
    code, text, _ = formation("fly", "paper", *SHORT, "--no-aero", "--out", str(out))
    assert code == 0 and "point mass" in text
    assert set(RUN_FILES) <= {p.name for p in out.iterdir()}
    assert "formation fly" in (out / "scenario.yaml").read_text()
    code, text, _ = formation("report", str(out))
    assert code == 0 and (out / "report.html").exists()


def test_fly_without_rotorpy_names_the_extra(monkeypatch):
    for name in [m for m in sys.modules if m == "rotorpy" or m.startswith("rotorpy.")] or ["rotorpy"]:
        monkeypatch.setitem(sys.modules, name, None)
    monkeypatch.setitem(sys.modules, "rotorpy", None)
    assert_refused(("fly", "paper"),
                   'formation fly needs the flight extra: pip install "formation-toolkit[flight]"')


@pytest.mark.parametrize("args, message", [
    (("--wind", "gale"), "--wind"),
    (("--wind", "constant:1,2"), "3 numbers"),
    (("--wind", "dryden:0,0,0,1,1,x"), "6 comma-separated numbers"),
    (("--vehicle", "blimp"), "--vehicle"),
    (("--attitude-gain-scale", "0"), "--attitude-gain-scale"),
    (("--inner-rate", "33"), "--inner-rate"),
    (("--design", "1,2"), "design"),
    (("--set", "time.dt=-1"), "time.dt"),
])
def test_fly_refuses_bad_input_in_one_line(args, message):
    assert_refused(("fly", "paper", *args), message)


def test_dryden_wind_without_torch_is_one_line(monkeypatch):
    """RotorPy 3.0's Dryden module imports torch (not installed by the flight extra)."""
    monkeypatch.setitem(sys.modules, "torch", None)
    for name in [m for m in sys.modules if m.startswith("rotorpy.wind.dryden")]:
        monkeypatch.delitem(sys.modules, name)
    assert_refused(("fly", "paper", "--wind", "dryden:0,0,0,1,1,1", *SHORT), "needs torch")


# -- drag feedforward and draws ---------------------------------------------------------------

@pytest.mark.parametrize("vehicle", ["hummingbird", "crazyflie"])
def test_the_drag_feedforward_is_rotorpys_own_aerodynamic_force(vehicle):
    """aero_force equals RotorPy's body wrench with aerodynamics on minus off, in the world frame."""
    import importlib

    from rotorpy.vehicles.multirotor import Multirotor
    from scipy.spatial.transform import Rotation

    from formation.flight.fleet import aero_force

    params = importlib.import_module(f"rotorpy.vehicles.{vehicle}_params").quad_params
    with_aero, without = Multirotor(params, aero=True), Multirotor(params, aero=False)
    rng = np.random.default_rng(4)
    for _ in range(5):
        rotation = Rotation.from_euler("xyz", rng.normal(0.0, 0.3, 3))
        state = {"q": rotation.as_quat(), "v": rng.normal(0.0, 5.0, 3), "w": rng.normal(0.0, 1.0, 3),
                 "rotor_speeds": rng.uniform(400.0, 600.0, 4)}
        body = rotation.as_matrix().T @ state["v"]
        on = with_aero.compute_body_wrench(state["w"], state["rotor_speeds"], body)[0]
        off = without.compute_body_wrench(state["w"], state["rotor_speeds"], body)[0]
        expected = rotation.as_matrix() @ (on - off)
        assert np.linalg.norm(expected) > 1e-3
        np.testing.assert_allclose(aero_force(with_aero, state), expected, rtol=1e-12, atol=1e-15)


def test_drag_feedforward_keeps_the_hummingbird_on_the_leaders_speed():
    """At 7 m/s the Hummingbird's drag is ~3.7 m/s^2, beyond the 2 m/s^2 bound: without the
    feedforward the swarm falls behind the leader, with it it keeps the point mass's pace."""
    from formation.flight import FlightSettings, WindSpec, fly

    scenario = load_scenario("paper", overrides=["time.horizon=4"])
    lag = {}
    for feedforward in (False, True):
        settings = FlightSettings("hummingbird", WindSpec("none"), aero=True,
                                  drag_feedforward=feedforward)
        result = fly(scenario, FMINCON, settings, record=True)
        flown, point_mass = result.flown.traces[0], result.point_mass.traces[0]
        steps = min(len(flown.time), len(point_mass.time))
        lag[feedforward] = float(np.abs(flown.positions[steps - 1] - point_mass.positions[steps - 1]).max())
    assert lag[True] < 0.25 * lag[False]


def test_fly_draws_flies_each_draws_scenario_and_jobs_do_not_change_it():
    from formation.flight import FlightSettings, WindSpec, fly, fly_draws
    from formation.scenario.loading import build
    from formation.scenario.uncertainty import apply_draw

    scenario = load_scenario("paper", overrides=["time.horizon=0.5"])
    settings = FlightSettings("crazyflie", WindSpec("none"), aero=False)
    serial = fly_draws(scenario, FMINCON, settings, draws=2, seed=5)
    parallel = fly_draws(scenario, FMINCON, settings, draws=2, seed=5, jobs=2)
    assert serial.values == scenario.uncertainty.sample(2, 5) and serial.seed == 5
    drawn = build(apply_draw(scenario.tree, serial.values[1]), scenario.source)
    single = fly(drawn, FMINCON, settings).row(0)
    for rows in (serial.rows, parallel.rows):
        assert [{k: v for k, v in row.items() if k != "flight"} for row in rows][1] == \
            {k: v for k, v in single.items() if k != "flight"}
    assert serial.rows[0]["min_agent_distance"] != serial.rows[1]["min_agent_distance"]
    summary = serial.summary()
    assert summary["draws"] == 2 and summary["flown"]["failures"] == 2  # not settled in 0.5 s


def test_fly_draws_command_prints_each_draw_and_writes_flights_json(tmp_path):
    out = tmp_path / "flights"
    code, text, _ = formation("fly", "paper", "--draws", "2", "--draw-seed", "3", "--no-aero",
                              "--vehicle", "crazyflie", "--set", "time.horizon=0.3", "--out", str(out))
    assert code == 0
    assert text.count("draw ") >= 2 and "flown: 2 of 2 failed" in text
    document = json.loads((out / "flights.json").read_text())
    assert document["summary"]["seed"] == 3 and len(document["draws"]) == 2
    assert document["draws"][0]["values"] != document["draws"][1]["values"]


def test_fly_draws_needs_an_uncertainty_section(tmp_path):
    assert_refused(("fly", "paper", "--draws", "2", "--set", "uncertainty=null"), "uncertainty")


@pytest.mark.parametrize("args, option", [(("--draw-seed", "3"), "--draw-seed"), (("--jobs", "2"), "--jobs")])
def test_draw_options_without_draws_are_refused(args, option):
    assert_refused(("fly", "paper", *args), option)


def test_the_disturbance_observer_rejects_a_wind_the_drag_model_does_not_know():
    """In a 3 m/s wind the drag feedforward (at ground speed) is wrong by the wind's drag; the
    observer's estimate of it brings the flight back to the point mass."""
    from formation.flight import FlightSettings, WindSpec, fly

    scenario = load_scenario("paper", overrides=["time.horizon=3"])
    gap = {}
    for observer in (0.0, 0.2):
        settings = FlightSettings("hummingbird", WindSpec("constant", (3.0, 0.0, 0.0)), aero=True,
                                  disturbance_observer=observer)
        result = fly(scenario, FMINCON, settings, record=True)
        flown, point_mass = result.flown.traces[0], result.point_mass.traces[0]
        steps = min(len(flown.time), len(point_mass.time))
        gap[observer] = float(np.abs(flown.positions[steps - 1] - point_mass.positions[steps - 1]).max())
    assert gap[0.2] < 0.5 * gap[0.0]
