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
