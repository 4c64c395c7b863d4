"""The vehicle dynamics (issue 26): what a user relies on of the unicycle (fixed wing) and the
quadrotor, and the paper flown with each on both backends, bit for bit.

The conformance kit (numpy and kernels, 2-D and 3-D) runs on both from
tests/test_conformance.py and tests/test_kernel_conformance.py as on every registered plug-in.
"""

from __future__ import annotations

import numpy as np
import pytest

import formation
from formation.engine import fast
from formation.plugins.dynamics import DoubleIntegrator
from formation.plugins.quadrotor import Quadrotor
from formation.plugins.unicycle import Unicycle

DT = 0.1
FMINCON = [24.0777, 0.0021, 66.2946, 16.8299, 22.0434, 50.8013]
GA = [91.9202, 1.5019, 82.4238, 14.4036, 34.2422, 409.6430]
#: the paper's fmincon and GA designs and one in between (the paper's initial point flies
#: to the 3000 s horizon on some vehicles: minutes on numpy)
DESIGNS = [FMINCON, GA, [40.0, 1.0, 70.0, 15.0, 28.0, 200.0]]


def _params(component, batch, **per_candidate):
    """``component``'s tunables as the engine passes them, some set per candidate."""
    return component.tunable_values(per_candidate, batch)


def _horizontal(velocities):
    return np.sqrt(velocities[..., 0] ** 2 + velocities[..., 1] ** 2)


# -- unicycle ------------------------------------------------------------------------------

@pytest.mark.parametrize("dim", [2, 3])
def test_unicycle_keeps_speed_turn_rate_and_climb_within_bounds(dim):
    """Random commands, some far beyond every bound, from rest and from random velocities:
    after every step the horizontal speed is in [min_speed, max_speed], the heading turned by
    at most max_turn_rate dt, the speed changed by at most max_acceleration dt, and in 3-D the
    climb rate is within max_climb_rate (all to 1e-12)."""
    rng = np.random.default_rng(26)
    batch, agents = 6, 5
    model = Unicycle()
    params = _params(model, batch, min_speed=rng.uniform(1.0, 4.0, batch),
                     max_speed=rng.uniform(8.0, 15.0, batch),
                     max_turn_rate=rng.uniform(0.1, 1.0, batch),
                     max_acceleration=rng.uniform(0.5, 3.0, batch),
                     max_climb_rate=rng.uniform(0.5, 4.0, batch))
    low, high = params["min_speed"][:, None], params["max_speed"][:, None]
    turn, accel = params["max_turn_rate"][:, None], params["max_acceleration"][:, None]
    r = rng.normal(0.0, 10.0, (batch, agents, dim))
    v = rng.normal(0.0, 6.0, (batch, agents, dim))
    v[0] = 0.0                                           # a run that starts at rest
    for k in range(300):
        u = rng.normal(0.0, 1.0, (batch, agents, dim)) * rng.choice([0.1, 2.0, 50.0],
                                                                     (batch, agents, 1))
        r_next, v_next = model.step(r, v, u, DT, params)
        speed = _horizontal(v_next)
        assert np.all(speed >= low * (1 - 1e-12)) and np.all(speed <= high * (1 + 1e-12))
        if k > 0:     # from the second step on, heading and speed are the model's own
            before, after = v[..., :2], v_next[..., :2]
            cross = before[..., 0] * after[..., 1] - before[..., 1] * after[..., 0]
            dot = np.sum(before * after, axis=-1)
            assert np.all(np.abs(np.arctan2(cross, dot)) <= turn * DT * (1 + 1e-9) + 1e-12)
            assert np.all(np.abs(speed - _horizontal(v)) <= accel * DT * (1 + 1e-9) + 1e-12)
        if dim == 3:
            assert np.all(np.abs(v_next[..., 2]) <= params["max_climb_rate"][:, None] + 1e-12)
        r, v = r_next, v_next
    assert np.all(np.isfinite(r))


def test_unicycle_straight_line_is_the_double_integrator_along_the_path():
    """A command along the velocity (speed kept inside the band) flies the double
    integrator's trajectory: positions and velocities within 1e-9 (relative) over 200 steps."""
    rng = np.random.default_rng(7)
    batch, agents, dim = 3, 4, 2
    heading = rng.normal(0.0, 1.0, (batch, agents, dim))
    heading /= np.linalg.norm(heading, axis=-1, keepdims=True)
    r0 = rng.normal(0.0, 20.0, (batch, agents, dim))
    model, point = Unicycle(min_speed=1.0, max_speed=30.0), DoubleIntegrator()
    params, free = _params(model, batch), _params(point, batch)
    r_u, v_u = r0, 8.0 * heading
    r_p, v_p = r0, 8.0 * heading
    for k in range(200):
        along = 1.5 * np.sin(0.05 * k + np.arange(agents))[None, :, None]
        u = along * heading
        r_u, v_u = model.step(r_u, v_u, u, DT, params)
        r_p, v_p = point.step(r_p, v_p, u, DT, free)
    np.testing.assert_allclose(r_u, r_p, rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(v_u, v_p, rtol=1e-9, atol=1e-9)


def test_unicycle_speed_stops_exactly_at_the_bound_within_a_step():
    """A speed that reaches max_speed mid-step: the path length is the exact integral."""
    model = Unicycle(min_speed=1.0, max_speed=10.0, max_acceleration=5.0)
    r, v, u = np.zeros((1, 1, 2)), np.array([[[9.9, 0.0]]]), np.array([[[4.0, 0.0]]])
    r_next, v_next = model.step(r, v, u, DT, _params(model, 1))
    t_hit = (10.0 - 9.9) / 4.0                          # then at 10 m/s for the rest
    expected = 9.9 * t_hit + 0.5 * 4.0 * t_hit ** 2 + 10.0 * (DT - t_hit)
    assert r_next[0, 0, 0] == pytest.approx(expected, rel=1e-14)
    assert v_next[0, 0, 0] == 10.0


def test_unicycle_starts_from_rest_along_the_command_at_min_speed():
    model = Unicycle(min_speed=3.0)
    v = np.zeros((1, 2, 2))
    u = np.array([[[0.0, 2.0], [0.0, 0.0]]])            # agent 1: no command: +x
    _, v_next = model.step(np.zeros_like(v), v, u, DT, _params(model, 1))
    np.testing.assert_allclose(v_next[0], [[0.0, 3.0 + 2.0 * DT], [3.0, 0.0]], atol=1e-12)


# -- quadrotor -----------------------------------------------------------------------------

@pytest.mark.parametrize("dim", [2, 3])
def test_quadrotor_thrust_and_tilt_limits_hold(dim):
    """Commands far beyond the limits are granted within them (thrust + gravity within
    max_tilt of vertical and of norm at most max_thrust_ratio g; in 2-D the horizontal part
    within min(g tan(max_tilt), g sqrt(ratio^2 - 1))), a command within them unchanged, and
    the achieved acceleration settles on the granted one under a held command."""
    rng = np.random.default_rng(3)
    batch, agents = 5, 4
    model = Quadrotor()
    params = _params(model, batch, max_tilt=rng.uniform(0.1, 1.0, batch),
                     max_thrust_ratio=rng.uniform(1.1, 3.0, batch))
    g = model.gravity
    tilt, ratio = params["max_tilt"][:, None], params["max_thrust_ratio"][:, None]
    u = rng.normal(0.0, 30.0, (batch, agents, dim))
    granted = model.granted(u, params)
    if dim == 3:
        thrust = granted + np.array([0.0, 0.0, g])
        norm = np.linalg.norm(thrust, axis=-1)
        assert np.all(norm <= ratio * g * (1 + 1e-12))
        angle = np.arctan2(_horizontal(thrust), thrust[..., 2])
        assert np.all(angle <= tilt + 1e-12)
    else:
        cap = np.minimum(g * np.tan(tilt), g * np.sqrt(ratio ** 2 - 1.0))
        assert np.all(_horizontal(granted) <= cap * (1 + 1e-12))
    small = 1e-3 * u
    np.testing.assert_array_equal(model.granted(small, params)[..., :2], small[..., :2])
    r, v = np.zeros_like(u), np.zeros_like(u)
    internal = np.zeros((batch, agents, 2 * dim))
    for _ in range(100):                                   # 10 s: the 12 rad/s lag settles
        r, v, internal = model.step(r, v, u, DT, params, internal)
    np.testing.assert_allclose(internal[..., :dim], granted, atol=1e-9)
    np.testing.assert_allclose(internal[..., dim:], 0.0, atol=1e-9)


def test_quadrotor_with_a_fast_loop_and_no_drag_converges_to_the_double_integrator():
    """Random held commands within the limits: the gap to the double integrator after 5 s
    shrinks in proportion to 1 / attitude_frequency (the lag's delay 2 zeta / w), below
    5e-3 m at 1000 rad/s."""
    rng = np.random.default_rng(11)
    batch, agents, dim = 2, 3, 3
    u_all = rng.normal(0.0, 0.8, (50, batch, agents, dim))
    point = DoubleIntegrator()
    gaps = []
    for omega in (100.0, 1000.0):
        model = Quadrotor(attitude_frequency=omega, max_tilt=1.2, max_thrust_ratio=4.0)
        params = _params(model, batch)
        r_q = v_q = r_p = v_p = np.zeros((batch, agents, dim))
        internal = np.zeros((batch, agents, 2 * dim))
        for u in u_all:
            r_q, v_q, internal = model.step(r_q, v_q, u, DT, params, internal)
            r_p, v_p = point.step(r_p, v_p, u, DT, _params(point, batch))
        gaps.append(np.max(np.abs(r_q - r_p)))
    assert gaps[1] < 5e-3
    assert gaps[1] < gaps[0] / 5.0


def test_paper_fmincon_on_a_fast_quadrotor_settles_as_the_point_mass():
    """The paper's fmincon design on the quadrotor with no drag: at attitude_frequency 1000
    rad/s the settling time is within 0.5 s of the point mass's (34.0 s), the closest pair
    within 1e-3 m and every recorded position within 0.1 m; the position gap shrinks as
    1 / attitude_frequency (within 0.01 m at 10 000 rad/s; measured 0.078 and 0.0078 m)."""
    def fly(dynamics):
        scenario = formation.load_scenario("paper", overrides=[f"dynamics={dynamics}"])
        return formation.simulate(scenario, design=[FMINCON], record=True, backend="numpy")

    def position_gap(run):
        steps = min(len(point.traces[0].time), len(run.traces[0].time))
        return float(np.max(np.abs(point.traces[0].positions[:steps]
                                   - run.traces[0].positions[:steps])))

    point = fly("{kind: double-integrator}")
    quad = fly("{kind: quadrotor, attitude_frequency: 1000.0, drag: 0.0}")
    faster = fly("{kind: quadrotor, attitude_frequency: 10000.0, drag: 0.0}")
    assert bool(quad.feasible[0]) and bool(point.feasible[0])
    assert abs(float(quad.settling_time[0]) - float(point.settling_time[0])) <= 0.5
    assert abs(float(quad.min_agent_distance[0]) - float(point.min_agent_distance[0])) <= 1e-3
    assert position_gap(quad) <= 0.1
    assert position_gap(faster) <= 0.01


# -- the paper on both backends ---------------------------------------------------------------

@pytest.mark.skipif(not fast.available(), reason="numba is not installed")
@pytest.mark.parametrize("dynamics", ["{kind: unicycle}",
                                      "{kind: unicycle, min_speed: 5.0, max_turn_rate: 0.3}",
                                      "{kind: quadrotor}",
                                      "{kind: quadrotor, attitude_frequency: 30.0, drag: 0.1}"])
def test_paper_runs_bit_identically_on_numpy_and_compiled(dynamics):
    """Three designs in one batch: every metric, step count and failure the same on both
    backends, bit for bit."""
    scenario = formation.load_scenario("paper", overrides=[f"dynamics={dynamics}"])
    numpy_run = formation.simulate(scenario, design=DESIGNS, backend="numpy")
    compiled_run = formation.simulate(scenario, design=DESIGNS, backend="compiled")
    assert numpy_run.metrics.keys() == compiled_run.metrics.keys()
    for name, values in numpy_run.metrics.items():
        np.testing.assert_array_equal(compiled_run.metrics[name], values, err_msg=name)
    np.testing.assert_array_equal(compiled_run.steps, numpy_run.steps)
    assert compiled_run.failure == numpy_run.failure
