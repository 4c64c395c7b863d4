"""The stability analysis linearises the scenario's own dynamics and asks terms for closed forms.

- drag changes the continuous poles, which match ``control.linearize`` of an
  ``nlsys`` written here from the scenario's ``Dynamics.derivative``;
- the sampled verdict is the scenario's own discretisation (zoh with drag:
  the exact discretisation of the continuous plant);
- a third party's dynamics is linearised through its own right-hand side
  (analytic Jacobian or central differences);
- the closed-form ring radius comes from the terms' ``ring_acceleration``
  hook; a term without it leaves the numerical equilibrium search alone;
- formation/analysis imports no built-in plug-in.
"""

from __future__ import annotations

import ast
import copy
import dataclasses
import json
from pathlib import Path

import numpy as np
import pytest

import formation
from formation.analysis import AnalysisError, ClosedLoop, analyse, equilibrium, operating_point
from formation.analysis.equilibrium import ring_balance_radius, ring_radius
from formation.analysis.linearise import linearise
from formation.analysis.prefilter import StabilityPrefilter
from formation.cli.main import main
from formation.interfaces import ControllerTerm, Dynamics, StepContext, column
from formation.params import Param
from formation.plugins.dynamics import DoubleIntegrator
from formation.plugins.terms import (InverseDistanceRepulsion, LeaderRingSpring, LeaderVelocityMatch,
                                     ObstaclePowerRepulsion, UnitVectorRepulsion, VelocityConsensus)

FMINCON = [24.0777, 0.0021, 66.2946, 16.8299, 22.0434, 50.8013]
DRAG = 0.1
ANALYSIS = Path(formation.__file__).parent / "analysis"


def matched_distance(ours, theirs) -> float:
    """Largest distance between two pole sets matched one to one."""
    from scipy.optimize import linear_sum_assignment

    cost = np.abs(np.asarray(ours)[:, None] - np.asarray(theirs)[None, :])
    rows, cols = linear_sum_assignment(cost)
    return float(cost[rows, cols].max())


def own_linearize(scenario, offsets, design=FMINCON):
    """Poles of ``control.linearize`` of an nlsys written from the scenario's own dynamics."""
    import control

    model = scenario.model
    point = operating_point(scenario, "avoidance")
    loop = ClosedLoop(scenario, design, point)
    agents, dim = offsets.shape
    n = agents * dim
    lr, lv = point.leader_position, point.leader_velocity

    def update(t, x, u, params):
        rho = x[:n].reshape(1, agents, dim)
        w = x[n:].reshape(1, agents, dim)
        total = loop.acceleration(rho[:, None], w[:, None])[:, 0] + u.reshape(1, agents, dim)
        total, _ = model.limits.limit(total, lv + w)
        dr_dt, dv_dt = model.dynamics.derivative(lr + rho, lv + w, total,
                                                 model.dynamics.tunable_values({}, 1))
        return np.concatenate([(dr_dt - lv).ravel(), dv_dt.ravel()])

    system = control.nlsys(update, None, states=2 * n, inputs=n, outputs=2 * n)
    x0 = np.concatenate([offsets.ravel(), np.zeros(n)])
    linear = control.linearize(system, x0, np.zeros(n), eps=1e-6)
    return np.linalg.eigvals(np.asarray(linear.A))


def with_dynamics(scenario, dynamics):
    """A shallow copy of ``scenario`` whose agents move by ``dynamics``."""
    other = copy.copy(scenario)
    other.model = dataclasses.replace(scenario.model, dynamics=dynamics)
    return other


def with_term(scenario, term_id, term):
    other = copy.copy(scenario)
    terms = dict(scenario.model.terms)
    terms[term_id] = term
    other.model = dataclasses.replace(scenario.model, terms=terms)
    return other


@pytest.fixture(scope="module")
def dragged():
    return formation.load_scenario("paper", [f"dynamics.drag={DRAG}"])


@pytest.fixture(scope="module")
def drag_free_analysis(paper):
    return analyse(paper, FMINCON, settling=False, margins=False, starts=2)


# -- the double integrator's continuous model -----------------------------------------

@pytest.mark.parametrize("integrator", ["zoh", "rk4"])
@pytest.mark.parametrize("drag", [0.0, 0.7])
def test_double_integrator_derivative_is_what_step_integrates(integrator, drag):
    from scipy.integrate import solve_ivp

    dynamics = DoubleIntegrator(integrator=integrator, drag=drag)
    rng = np.random.default_rng(3)
    r, v, u = (rng.normal(size=(2, 3, 2)) for _ in range(3))
    dt = 0.1
    own = dynamics.tunable_values({}, len(r))

    def rhs(t, x):
        dr, dv = dynamics.derivative(x[:12].reshape(r.shape), x[12:].reshape(v.shape), u, own)
        return np.concatenate([dr.ravel(), dv.ravel()])

    sol = solve_ivp(rhs, (0.0, dt), np.concatenate([r.ravel(), v.ravel()]), rtol=1e-12, atol=1e-14)
    r1, v1 = dynamics.step(r, v, u, dt, own)
    tol = 1e-11 if integrator == "zoh" else 1e-7        # rk4: its own truncation error
    assert np.allclose(np.concatenate([r1.ravel(), v1.ravel()]), sol.y[:, -1], atol=tol, rtol=0)


def test_double_integrator_jacobian_matches_central_differences():
    from formation.analysis.plant import AnalysisPlant

    dynamics = DoubleIntegrator(drag=0.7)
    rng = np.random.default_rng(4)
    r, v, u = (rng.normal(size=(2, 3, 2)) for _ in range(3))
    analytic = dynamics.derivative_jacobian(r, v, u, dynamics.tunable_values({}, len(r)))
    numeric = AnalysisPlant(dynamics, np.zeros(2), np.zeros(2), 0.1)._numeric_jacobian(r, v, u)
    for ours, theirs in zip(analytic, numeric):
        assert ours.shape == theirs.shape
        assert np.allclose(ours, theirs, atol=1e-9)


# -- drag ----------------------------------------------------------------------------

def test_analyze_with_drag_matches_control_linearize_of_its_own_dynamics(dragged, paper, capsys,
                                                                         drag_free_analysis):
    code = main(["analyze", "paper", "--design", ",".join(map(str, FMINCON)), "--set",
                 f"dynamics.drag={DRAG}", "--no-settling", "--starts", "2", "--json"])
    assert code == 0
    out = json.loads(capsys.readouterr().out)
    assert out["dynamics"] == f"double-integrator(integrator=zoh, drag={DRAG:g})"
    poles = np.array([complex(re, im) for re, im in out["poles"]])
    offsets = np.array(out["equilibrium"])
    assert matched_distance(poles, own_linearize(dragged, offsets)) < 1e-6
    assert out["linearize_max_pole_difference"] < 1e-6
    # not the drag-free model's poles, nor its equilibrium (the agents lag to hold the
    # leader's speed against the drag, so the closed-form ring does not apply)
    assert matched_distance(poles, drag_free_analysis.linearisation.poles) > 1e-2
    assert out["closed_form_radius"] is None
    assert not np.allclose(np.linalg.norm(offsets, axis=1), drag_free_analysis.equilibrium.radius,
                           rtol=1e-3)
    # every agent's command holds the leader's speed against the drag
    loop = ClosedLoop(dragged, FMINCON, operating_point(dragged, "avoidance"))
    command = loop.acceleration(offsets[None, None], np.zeros((1, 1) + offsets.shape))[0, 0]
    assert np.allclose(command, DRAG * loop.point.leader_velocity, atol=1e-9)


def test_drag_free_poles_unchanged_and_match_their_own_nlsys(paper, drag_free_analysis):
    lin = drag_free_analysis.linearisation
    assert drag_free_analysis.closed_form_radius == pytest.approx(8.168987234, abs=1e-8)
    assert lin.dynamics_source == "analytic"
    assert lin.slowest.pole.real == pytest.approx(-0.366226, abs=1e-6)
    assert matched_distance(lin.poles, own_linearize(paper, drag_free_analysis.equilibrium.offsets)) < 1e-6


@pytest.mark.parametrize("integrator", ["zoh", "rk4"])
def test_sampled_verdict_uses_the_scenarios_own_discretisation(dragged, integrator):
    from scipy.linalg import expm

    scenario = with_dynamics(dragged, DoubleIntegrator(integrator=integrator, drag=0.2))
    loop = ClosedLoop(scenario, FMINCON, operating_point(scenario, "avoidance"))
    eq = equilibrium(loop, starts=2)
    lin = linearise(loop, eq.offsets)
    n, dt = loop.size, loop.model.dt
    # the exact (zoh) discretisation of r' = v, v' = u - 0.2 v, and its rk4 approximation
    f_x = np.block([[np.zeros((n, n)), np.eye(n)], [np.zeros((n, n)), -0.2 * np.eye(n)]])
    f_u = np.vstack([np.zeros((n, n)), np.eye(n)])
    block = np.zeros((3 * n, 3 * n))
    block[:2 * n, :2 * n] = f_x * dt
    block[:2 * n, 2 * n:] = f_u * dt
    exact = expm(block)
    phi_x, phi_u = exact[:2 * n, :2 * n], exact[:2 * n, 2 * n:]
    if integrator == "rk4":
        k = f_x * dt
        phi_x = np.eye(2 * n) + k + k @ k / 2 + k @ k @ k / 6 + k @ k @ k @ k / 24
        phi_u = (np.eye(2 * n) + k / 2 + k @ k / 6 + k @ k @ k / 24) @ f_u * dt
    expected = np.linalg.eigvals(phi_x + phi_u @ lin.command)
    assert matched_distance(lin.sampled_poles, expected) < 1e-8
    drag_free = np.linalg.eigvals(np.eye(2 * n) + np.block(
        [[np.zeros((n, n)), np.eye(n) * dt], [np.zeros((n, n)), np.zeros((n, n))]])
        + np.vstack([np.eye(n) * dt**2 / 2, np.eye(n) * dt]) @ lin.command)
    assert matched_distance(lin.sampled_poles, drag_free) > 1e-3


def test_no_equilibrium_when_the_limits_cannot_hold_the_leaders_speed(paper):
    # 0.5 1/s of drag at the leader's 7.07 m/s needs 3.5 m/s^2, beyond the 2 m/s^2 limit
    scenario = formation.load_scenario("paper", ["dynamics.drag=0.5"])
    with pytest.raises(AnalysisError, match="needs a command of 3.536 m/s\\^2, which the limits clip"):
        analyse(scenario, FMINCON, settling=False, starts=2)
    pre = StabilityPrefilter(scenario)
    assert not pre.unstable([FMINCON]).any() and not pre.last["found"].any()


# -- a third party's dynamics --------------------------------------------------------

class QuadraticDrag(Dynamics):
    """``r' = v``, ``v' = u - k |v| v``, stepped by explicit midpoint (a test's plug-in)."""

    params = (Param("k", "1/m", "quadratic drag coefficient", 0.02, lower=0.0),)

    def derivative(self, positions, velocities, acceleration, params):
        speed = np.linalg.norm(velocities, axis=-1, keepdims=True)
        return velocities, acceleration - self.k * speed * velocities

    def step(self, positions, velocities, acceleration, dt, params):
        dr, dv = self.derivative(positions, velocities, acceleration, params)
        mid_v = velocities + 0.5 * dt * dv
        dr, dv = self.derivative(positions + 0.5 * dt * dr, mid_v, acceleration, params)
        return positions + dt * dr, velocities + dt * dv


class QuadraticDragAnalytic(QuadraticDrag):
    """The same with its analytic Jacobian."""

    def derivative_jacobian(self, positions, velocities, acceleration, params):
        batch, agents, dim = velocities.shape
        n = agents * dim
        speed = np.linalg.norm(velocities, axis=-1)[..., None, None]
        unit = velocities[..., :, None] / np.where(speed[..., 0] > 0, speed[..., 0], 1.0)[..., None]
        blocks = -self.k * (speed * np.eye(dim) + speed * unit * np.swapaxes(unit, -1, -2))
        d_vv = np.zeros((batch, agents, dim, agents, dim))
        for i in range(agents):
            d_vv[:, i, :, i, :] = blocks[:, i]
        d_state = np.zeros((batch, 2 * n, 2 * n))
        d_state[:, :n, n:] = np.eye(n)
        d_state[:, n:, n:] = d_vv.reshape(batch, n, n)
        d_input = np.zeros((batch, 2 * n, n))
        d_input[:, n:] = np.eye(n)
        return d_state, d_input


class StepOnly(Dynamics):
    def step(self, positions, velocities, acceleration, dt, params):
        return positions + velocities * dt, velocities + acceleration * dt


@pytest.mark.parametrize("cls, source", [(QuadraticDrag, "numeric"),
                                         (QuadraticDragAnalytic, "analytic")])
def test_third_party_dynamics_is_linearised_through_its_own_derivative(paper, drag_free_analysis,
                                                                       cls, source):
    scenario = with_dynamics(paper, cls(k=0.02))
    result = analyse(scenario, FMINCON, settling=False, margins=False, starts=2)
    lin = result.linearisation
    assert lin.dynamics_source == source
    assert result.dynamics == f"{cls.__name__}(k=0.02)"
    assert matched_distance(lin.poles, own_linearize(scenario, result.equilibrium.offsets)) < 1e-6
    assert matched_distance(lin.poles, drag_free_analysis.linearisation.poles) > 1e-2
    # the velocity block is the drag's derivative at the leader's velocity, not -0 or -k|v|
    speed = float(np.linalg.norm(result.point.leader_velocity))
    unit = result.point.leader_velocity / speed
    n = lin.d_r.shape[0]
    expected = -0.02 * speed * (np.eye(2) + np.outer(unit, unit))
    assert np.allclose(lin.plant_state[n:n + 2, n:n + 2], expected, atol=1e-7)


def test_third_party_analytic_jacobian_agrees_with_central_differences(paper):
    scenario = with_dynamics(paper, QuadraticDrag(k=0.02))
    analytic = with_dynamics(paper, QuadraticDragAnalytic(k=0.02))
    loops = [ClosedLoop(s, FMINCON, operating_point(s, "avoidance")) for s in (scenario, analytic)]
    offsets = equilibrium(loops[0], starts=2).offsets
    numeric_lin, analytic_lin = (linearise(loop, offsets) for loop in loops)
    assert np.allclose(numeric_lin.plant_state, analytic_lin.plant_state, atol=1e-8)
    assert matched_distance(numeric_lin.poles, analytic_lin.poles) < 1e-6


def test_dynamics_without_derivative_is_refused(paper):
    scenario = with_dynamics(paper, StepOnly())
    with pytest.raises(AnalysisError, match="defines no derivative"):
        analyse(scenario, FMINCON, settling=False)


# -- the closed-form ring hook ---------------------------------------------------------

def ring_context(radius, agents, dim, leader_velocity):
    angles = 2 * np.pi * np.arange(agents) / agents + 0.3
    offsets = np.zeros((agents, dim))
    offsets[:, 0], offsets[:, 1] = radius * np.cos(angles), radius * np.sin(angles)
    leader = np.arange(dim, dtype=np.float64) + 5.0
    velocity = np.asarray(leader_velocity, dtype=np.float64)
    ctx = StepContext(0, 0.0, (leader + offsets)[None], np.broadcast_to(velocity, (1, agents, dim)),
                      leader[None], velocity[None], np.zeros((1, 0, agents)),
                      np.zeros((1, 0, agents, dim)), np.zeros(0), np.full(1, np.inf),
                      np.ones(1, dtype=bool))
    ctx.mode = np.zeros(1, dtype=np.int64)
    return ctx, offsets / radius


@pytest.mark.parametrize("term, params", [
    (InverseDistanceRepulsion(), {"gain": np.array([3.0])}),
    (UnitVectorRepulsion(), {"gain": np.array([3.0])}),
    (VelocityConsensus(), {"gain": np.array([3.0])}),
    (LeaderRingSpring(ring_radius=1.5), {"gain": np.array([0.7])}),
    (LeaderVelocityMatch(), {"gain": np.array([3.0])}),
    (ObstaclePowerRepulsion(), {"gain": np.array([3.0]), "reach": np.array([30.0])}),
])
@pytest.mark.parametrize("agents, dim", [(3, 2), (4, 2), (5, 3)])
def test_ring_acceleration_is_the_terms_push_on_a_ring(term, params, agents, dim):
    for radius in (0.4, 2.0, 9.0):
        ctx, outward = ring_context(radius, agents, dim, np.linspace(1.0, 2.0, dim))
        acc = term.acceleration(ctx, params)[0]
        push = term.ring_acceleration(np.array([radius]), agents, params)
        assert push.shape == (1,)
        assert np.allclose(acc, push[0] * outward, atol=1e-12)


class PlainRingSpring(ControllerTerm):
    """``leader-ring-spring``'s arithmetic, without the closed-form hook (a third party's term)."""

    params = (Param("gain", "1/s^2", "stiffness", role="gain", lower=0.0),
              Param("ring_radius", "m", "rest distance", 1.5, lower=0.0))

    def acceleration(self, ctx, params):
        distance = ctx.leader_distance[..., None]
        return -column(params["gain"]) * ctx.leader_offset / distance * (distance - self.ring_radius)


def test_a_term_without_the_hook_falls_back_to_the_numerical_equilibrium(paper):
    spring_id = next(k for k, t in paper.model.terms.items() if isinstance(t, LeaderRingSpring))
    plain = with_term(paper, spring_id, PlainRingSpring(ring_radius=1.5))
    point = operating_point(plain, "avoidance")
    assert ring_balance_radius(ClosedLoop(paper, FMINCON, point)) == pytest.approx(
        ring_radius(24.0777, 0.662946, 1.5, 4), rel=1e-12)
    assert ring_balance_radius(ClosedLoop(plain, FMINCON, point)) is None
    result = analyse(plain, FMINCON, settling=False, margins=False, check=False, starts=2)
    assert result.closed_form_radius is None
    assert result.linearisation.sources[spring_id] == "numeric"
    assert np.allclose(result.equilibrium.radius, ring_radius(24.0777, 0.662946, 1.5, 4), rtol=1e-9)
    assert result.stable


# -- layering ----------------------------------------------------------------------------

def imported_modules(path: Path) -> list[str]:
    """Every module a source file imports, relative ones spelled with their leading dots."""
    out = []
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            out += [alias.name for alias in node.names]
        elif isinstance(node, ast.ImportFrom):
            module = "." * node.level + (node.module or "")
            sep = "" if module.endswith(".") else "."
            out += [module] + [module + sep + alias.name for alias in node.names]
    return out


def is_plugin_import(module: str) -> bool:
    parts = module.lstrip(".").split(".")
    return parts[0] == "plugins" or parts[:2] == ["formation", "plugins"]


def test_the_import_check_sees_plugin_imports(tmp_path):
    bad = tmp_path / "bad.py"
    bad.write_text("def f():\n    from ..plugins.terms import LeaderRingSpring\n"
                   "import formation.plugins.metrics\nfrom formation import plugins\n")
    assert sum(map(is_plugin_import, imported_modules(bad))) >= 3


def test_analysis_imports_no_builtin_plugin():
    files = sorted(ANALYSIS.glob("*.py"))
    assert len(files) >= 7
    offenders = {f.name: m for f in files for m in imported_modules(f) if is_plugin_import(m)}
    assert offenders == {}
