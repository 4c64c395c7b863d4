"""The stability analysis of stateful dynamics: the first-order actuator lag (issue 26).

The linearisation's state is ``[rho, w, z]`` with ``z`` the lag's achieved
accelerations. Checked here against models written in the test from the
scenario's own pieces (its terms through a ``StepContext`` as the engine
builds one, its limits, ``FirstOrderLag.derivative`` and ``.step``):

- ``tau = 0`` is the double integrator's analysis, and ``tau -> 0`` tends to
  it at first order, with the lag's own poles near ``-1/tau``;
- at ``tau = 0.2 s`` the continuous ``A`` and the sampled ``Phi`` are central
  differences of the nonlinear closed loop, continuous and one engine step;
- the lag slows and de-damps the formation (decay rate, phase margin,
  spectral radius all move the way a phase lag moves them), and the sampled
  verdict is what stepping the nonlinear loop from near the equilibrium does;
- the settling prediction carries the lag's state from the simulation.
"""

from __future__ import annotations

import json

import numpy as np
import pytest

import formation
from formation.analysis import AnalysisError, ClosedLoop, analyse, equilibrium, operating_point
from formation.analysis.linearise import linearise, loop_margins
from formation.analysis.plant import replay_internal
from formation.analysis.prefilter import StabilityPrefilter
from formation.cli.main import main
from formation.interfaces import StatefulDynamics, StepContext
from formation.params import Param

FMINCON = [24.0777, 0.0021, 66.2946, 16.8299, 22.0434, 50.8013]
GA = [91.9202, 1.5019, 82.4238, 14.4036, 34.2422, 409.6430]
# drawn in the paper's box (numpy seed 0, design 135 of 1000): weak velocity feedback
# (x4 = k_vvl * 10 = 1.59) against a stiff ring spring; stable as a point mass
WEAKLY_DAMPED = [18.1387788, 46.9659436, 99.2167887, 1.58526392, 37.0993612, 204.860751]
TAU = 0.2


def lag_scenario(tau: float):
    return formation.load_scenario("paper", overrides=[f"dynamics={{kind: first-order-lag, "
                                                       f"tau: {tau!r}}}"])


def matched_distance(ours, theirs) -> float:
    """Largest distance between two pole sets matched one to one."""
    from scipy.optimize import linear_sum_assignment

    cost = np.abs(np.asarray(ours)[:, None] - np.asarray(theirs)[None, :])
    rows, cols = linear_sum_assignment(cost)
    return float(cost[rows, cols].max())


def linearised(scenario, design=FMINCON):
    loop = ClosedLoop(scenario, design, operating_point(scenario, "avoidance"))
    return loop, linearise(loop, equilibrium(loop, starts=2).offsets)


@pytest.fixture(scope="module")
def point_mass():
    return linearised(formation.load_scenario("paper"))[1]


@pytest.fixture(scope="module")
def lagged():
    scenario = lag_scenario(TAU)
    loop, lin = linearised(scenario)
    return scenario, loop, lin


class EngineLoop:
    """The nonlinear closed loop of one design, written from the scenario's pieces.

    The command is every term's acceleration at a ``StepContext`` built as the
    engine builds one (obstacles dropped, the avoidance gains), through the
    scenario's limits; the agents move by the dynamics' own ``derivative``
    (continuous) or ``step`` (one engine step, the leader moving ``dt`` on).
    States ``x = [rho, w, z]``, flattened agent-major.
    """

    def __init__(self, scenario, design, point):
        self.model = scenario.model
        self.params = scenario.candidate_params(scenario.design.as_batch(design))
        self.point = point
        self.agents = scenario.agents
        self.dim = self.model.initial_positions.shape[-1]
        self.n = self.agents * self.dim
        self.dynamics = self.model.dynamics
        self.own = self.dynamics.tunable_values(self.params.for_component("dynamics"), 1)

    def split(self, x):
        a, d, n = self.agents, self.dim, self.n
        return x[:n].reshape(1, a, d), x[n:2 * n].reshape(1, a, d), x[2 * n:].reshape(1, a, -1)

    def command(self, r, v):
        lr, lv = self.point.leader_position[None], self.point.leader_velocity[None]
        ctx = StepContext(0, self.point.t, r, v, lr, lv, np.zeros((1, 0, self.agents)),
                          np.zeros((1, 0, self.agents, self.dim)), np.zeros((1, 0)),
                          np.full(1, np.inf), np.ones(1, dtype=bool))
        ctx.mode = np.full(1, self.point.mode)
        total = np.zeros_like(r)
        for term_id, term in self.model.terms.items():
            own = dict(self.params.for_component(f"terms.{term_id}"))
            for gain, table in self.params.gains.get(term_id, {}).items():
                own[gain] = table[:, self.point.mode]
            total = total + term.acceleration(ctx, own)
        limited, _ = self.model.limits.limit(total, v)
        return limited

    def rhs(self, x):
        rho, w, z = self.split(x)
        r, v = self.point.leader_position + rho, self.point.leader_velocity + w
        dr, dv, dz = self.dynamics.derivative(r, v, self.command(r, v), self.own, z)
        return np.concatenate([(dr - self.point.leader_velocity).ravel(), dv.ravel(), dz.ravel()])

    def step(self, x):
        rho, w, z = self.split(x)
        lr, lv = self.point.leader_position, self.point.leader_velocity
        r, v = lr + rho, lv + w
        r1, v1, z1 = self.dynamics.step(r, v, self.command(r, v), self.model.dt, self.own, z)
        v1 = self.model.limits.limit_speed(v1)
        return np.concatenate([(r1 - (lr + lv * self.model.dt)).ravel(), (v1 - lv).ravel(),
                               z1.ravel()])

    def at_rest(self, offsets):
        rho = offsets[None]
        r, v = self.point.leader_position + rho, np.broadcast_to(self.point.leader_velocity,
                                                                 rho.shape)
        z = self.dynamics.steady_internal(v, self.command(r, v), self.own)
        return np.concatenate([rho.ravel(), np.zeros(self.n), z.ravel()])


def central_differences(function, x0, h=1e-5):
    columns = [(function(x0 + h * e) - function(x0 - h * e)) / (2 * h) for e in np.eye(len(x0))]
    return np.array(columns).T


# -- the limit tau -> 0 ----------------------------------------------------------------

def test_tau_zero_is_the_double_integrators_analysis(point_mass):
    _, lin = linearised(lag_scenario(0.0))
    # the lag's state is then inert (nothing reads it): left out, not eight spurious zeros
    assert lin.internal_states == [] and len(lin.dropped_internal) == 8
    assert lin.a.shape == point_mass.a.shape == (16, 16)
    assert matched_distance(lin.poles, point_mass.poles) < 1e-9
    assert matched_distance(lin.sampled_poles, point_mass.sampled_poles) < 1e-9
    assert lin.verdict == lin.sampled_verdict == "stable"
    assert lin.slowest.pole.real == pytest.approx(-0.366226, abs=1e-6)


def test_small_tau_tends_to_the_double_integrator_plus_the_lags_own_poles(point_mass):
    errors = []
    for tau in (1e-2, 1e-3):
        _, lin = linearised(lag_scenario(tau))
        poles = lin.poles
        assert len(lin.internal_states) == 8 and len(poles) == 24
        fast = poles[poles.real < -0.5 / tau]
        slow = poles[poles.real >= -0.5 / tau]
        assert len(fast) == 8                           # one per agent and axis, near -1/tau
        assert np.max(np.abs(tau * fast + 1.0)) < 3 * tau
        errors.append(matched_distance(slow, point_mass.poles))
        assert errors[-1] < 5 * tau
        # sampled: the lag's modes die within a step (e^(-dt/tau)), the rest near the point mass's
        sampled = lin.sampled_poles
        assert np.sum(np.abs(sampled) < 0.1) == 8
        assert matched_distance(sampled[np.abs(sampled) >= 0.1], point_mass.sampled_poles) < tau
    assert errors[1] < 0.2 * errors[0]                  # first order in tau


# -- tau = 0.2 s against the nonlinear loop, differenced here -------------------------------

def test_continuous_matrix_is_the_nonlinear_loops_central_differences(lagged):
    scenario, loop, lin = lagged
    assert lin.dropped_internal == []
    assert lin.internal_states == [f"z{i}_{k}" for i in range(1, 5) for k in (1, 2)]
    offsets = equilibrium(loop, starts=2).offsets
    engine = EngineLoop(scenario, FMINCON, loop.point)
    x0 = engine.at_rest(offsets)
    assert np.allclose(x0[16:], lin.internal_rest.ravel(), atol=1e-12)
    assert np.max(np.abs(engine.rhs(x0))) < 1e-10                      # an equilibrium
    expected = central_differences(engine.rhs, x0)
    assert np.max(np.abs(lin.a - expected)) < 1e-6 * np.max(np.abs(expected))
    # the lag's rows: dz/dt = (u - z) / tau, so d(dz/dt)/dz = -I / tau
    assert np.allclose(lin.a[16:, 16:], -np.eye(8) / TAU, atol=1e-6)


def test_sampled_matrix_is_one_engine_step_differenced(lagged):
    scenario, loop, lin = lagged
    offsets = equilibrium(loop, starts=2).offsets
    engine = EngineLoop(scenario, FMINCON, loop.point)
    x0 = engine.at_rest(offsets)
    assert np.max(np.abs(engine.step(x0) - x0)) < 1e-10                # at rest over a step
    expected = central_differences(engine.step, x0)
    assert np.max(np.abs(lin.step_matrix - expected)) < 1e-7
    # the exact hold of the lag: the achieved acceleration keeps e^(-dt/tau) of its gap
    assert np.allclose(np.diag(lin.step_matrix)[16:], np.exp(-loop.model.dt / TAU), atol=1e-9)


def test_linearize_check_and_margins_with_the_lag(lagged):
    scenario, _, lin = lagged
    result = analyse(scenario, FMINCON, settling=False, starts=2)
    assert result.linearize_difference < 1e-6
    assert result.margins["phase_margin"] == pytest.approx(loop_margins(lin)["phase_margin"])
    labels = [m.label for m in lin.modes]
    # turning stops through the lag: a damped pair -(1 +- sqrt(1 - 4 tau k)) / (2 tau),
    # k = k_vvl + A k_via
    k = 1.68299 + 4 * 0.00021                # x4 / 10 + 4 x2 / 10
    pair = np.roots([TAU, 1.0, k])
    rate = [m.pole for m in lin.modes if m.label == "rotation xy rate"]
    assert labels.count("rotation xy") == 1 and len(rate) == 2
    assert matched_distance(rate, pair) < 1e-8


# -- what the lag does --------------------------------------------------------------------

def test_the_lag_slows_and_de_damps_the_formation(point_mass):
    rates, margins, radii = [], [], []
    for tau in (0.0, 0.1, 0.2, 0.4):
        _, lin = linearised(lag_scenario(tau))
        rates.append(lin.slowest_decay_rate)
        margins.append(loop_margins(lin)["phase_margin"])
        radii.append(float(np.max(np.abs(lin.sampled_poles))))
    assert rates[0] == pytest.approx(point_mass.slowest_decay_rate, rel=1e-9)
    assert all(np.diff(rates) < 0)           # slower
    assert all(np.diff(margins) < 0)         # less phase margin: a lag adds phase lag
    assert all(np.diff(radii) > 0)           # the sampled loop decays more slowly per step
    assert margins[2] < margins[0] - 15.0


@pytest.mark.parametrize("tau, verdict", [(0.0, "stable"), (TAU, "unstable")])
def test_sampled_verdict_is_what_stepping_the_nonlinear_loop_does(tau, verdict):
    scenario = lag_scenario(tau)
    loop, lin = linearised(scenario, WEAKLY_DAMPED)
    assert lin.sampled_verdict == verdict
    offsets = equilibrium(loop, starts=2).offsets
    engine = EngineLoop(scenario, WEAKLY_DAMPED, loop.point)
    rest = engine.at_rest(offsets)[lin.kept]
    rng = np.random.default_rng(5)
    deviation = 1e-4 * rng.normal(size=len(rest))
    basis = lin.symmetry_basis
    free = np.eye(len(rest)) - basis @ basis.T
    deviation = free @ deviation
    full = engine.at_rest(offsets)
    x, d = full.copy(), deviation
    x[lin.kept] += deviation
    steps = 1500
    for _ in range(steps):
        x = engine.step(x)
        d = lin.step_matrix @ d
    nonlinear = free @ (x[lin.kept] - rest)
    # the linear model predicts the nonlinear loop's motion, up to second order
    assert np.linalg.norm(nonlinear - d) < 1e-2 * max(np.linalg.norm(d), np.linalg.norm(deviation))
    growth = np.linalg.norm(nonlinear) / np.linalg.norm(deviation)
    radius = float(np.max(np.abs(lin.sampled_poles)))
    if verdict == "unstable":       # 1500 steps at 1.0028 per step
        assert radius > 1.0 and growth > 5.0
    else:                           # at 0.9961 per step
        assert radius < 1.0 and growth < 1e-2


def test_prefilter_sees_the_lag(lagged):
    scenario, _, lin = lagged
    pre = StabilityPrefilter(scenario)
    assert not pre.unstable([FMINCON])[0]
    assert pre.last["spectral_radius"][0] == pytest.approx(np.max(np.abs(lin.sampled_poles)),
                                                           abs=1e-9)
    assert pre.last["max_real"][0] == pytest.approx(np.max(lin.reduced_poles.real), abs=1e-9)
    # the weakly damped design: stable as a point mass, rejected behind the lag
    assert StabilityPrefilter(lag_scenario(0.0)).unstable([WEAKLY_DAMPED]).tolist() == [False]
    assert StabilityPrefilter(scenario).unstable([WEAKLY_DAMPED]).tolist() == [True]


# -- the settling prediction ----------------------------------------------------------------

def test_replayed_internal_state_reproduces_the_recorded_run():
    from formation.engine.numpy_engine import run

    scenario = lag_scenario(TAU)
    params = scenario.candidate_params(scenario.design.as_batch(GA))
    trace = run(scenario.model, params, record=True).traces[0]
    dynamics = scenario.model.dynamics
    own = dynamics.tunable_values(params.for_component("dynamics"), 1)
    k = 200
    internal = replay_internal(dynamics, trace.positions, trace.velocities, trace.acceleration,
                               scenario.model.dt, own, k)
    r, v, _ = dynamics.step(trace.positions[k:k + 1], trace.velocities[k:k + 1],
                            trace.acceleration[k:k + 1], scenario.model.dt, own, internal[None])
    assert np.array_equal(r[0], trace.positions[k + 1])
    assert np.array_equal(v[0], trace.velocities[k + 1])
    assert np.max(np.abs(internal)) > 0.1               # the lag is far from caught up there


def test_settling_prediction_behind_the_lag():
    point_mass = analyse(formation.load_scenario("paper"), GA, starts=2, margins=False,
                         check=False).settling
    lagged = analyse(lag_scenario(TAU), GA, starts=2, margins=False, check=False).settling
    assert lagged.reason == "" and lagged.ratio is not None
    assert abs(lagged.ratio - 1.0) < 0.2
    # the lag lets the formation swing out further past the obstacle and come back later
    assert lagged.deviation > 5 * point_mass.deviation
    assert lagged.predicted > 2 * point_mass.predicted
    assert lagged.simulated > 2 * point_mass.simulated


# -- the command line, refusals ---------------------------------------------------------------

def test_cli_json_with_the_lag(capsys):
    code = main(["analyze", "paper", "--design", ",".join(map(str, FMINCON)), "--set",
                 f"dynamics={{kind: first-order-lag, tau: {TAU}}}", "--no-settling", "--starts",
                 "2", "--json"])
    assert code == 0
    out = json.loads(capsys.readouterr().out)
    assert out["dynamics"] == f"first-order-lag(tau={TAU:g})"
    assert out["internal_states"] == [f"z{i}_{k}" for i in range(1, 5) for k in (1, 2)]
    assert out["dropped_internal_states"] == []
    assert len(out["poles"]) == 24 and out["verdict"] == out["sampled_verdict"] == "stable"
    assert out["linearize_max_pole_difference"] < 1e-6


class NoRestLag(StatefulDynamics):
    """A lag that does not say where it rests (a test's plug-in)."""

    params = (Param("tau", "s", "lag", 0.2, lower=0.0),)

    def internal_size(self, dim):
        return dim

    def step(self, positions, velocities, acceleration, dt, params, internal):
        return positions + velocities * dt, velocities + internal * dt, \
            internal + (acceleration - internal) * dt / self.tau

    def derivative(self, positions, velocities, acceleration, params, internal):
        return velocities, internal, (acceleration - internal) / self.tau


class StepOnlyLag(NoRestLag):
    def steady_internal(self, velocities, acceleration, params):
        return np.array(acceleration)

    derivative = StatefulDynamics.derivative


@pytest.mark.parametrize("cls, message", [(NoRestLag, "defines no steady_internal"),
                                          (StepOnlyLag, "defines no derivative")])
def test_stateful_dynamics_the_analysis_cannot_use_is_refused_in_one_line(cls, message, capsys):
    import copy
    import dataclasses

    scenario = copy.copy(formation.load_scenario("paper"))
    scenario.model = dataclasses.replace(scenario.model, dynamics=cls())
    with pytest.raises(AnalysisError, match=message) as caught:
        analyse(scenario, FMINCON, settling=False)
    assert "\n" not in str(caught.value) and cls.__name__ in str(caught.value)
