"""Linearised stability analysis (formation.analysis, formation analyze).

The paper's fmincon design is the main subject: its avoidance-mode
equilibrium is a square whose radius has a closed form, its poles from the
analytic Jacobian must match control.linearize of the nonlinear closed loop,
and the linear model must predict the return to formation after the
obstacle within 20 % of the simulation.
"""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest

import formation
from formation.analysis import AnalysisError, ClosedLoop, analyse, equilibrium, operating_point
from formation.analysis.equilibrium import ring_radius
from formation.analysis.symmetry import shape_signature
from formation.analysis.linearise import linearise, loop_margins
from formation.analysis.prefilter import StabilityPrefilter
from formation.analysis.report import linearize_check
from formation.cli.main import main
from formation.interfaces import StepContext
from formation.plugins.formation_terms import LeaderOffsetSpring
from formation.plugins.terms import (InverseDistanceRepulsion, LeaderRingSpring, LeaderVelocityMatch,
                                     ObstaclePowerRepulsion, UnitVectorRepulsion, VelocityConsensus)

INITIAL = [20.0, 30.0, 50.0, 20.0, 30.0, 50.0]
FMINCON = [24.0777, 0.0021, 66.2946, 16.8299, 22.0434, 50.8013]
GA = [91.9202, 1.5019, 82.4238, 14.4036, 34.2422, 409.6430]
CHATTERS = [20.0, 100.0, 50.0, 100.0, 30.0, 50.0]   # k_vvl + 4 k_via = 50 1/s > 2 / dt


@pytest.fixture(scope="module")
def fmincon_loop(paper):
    return ClosedLoop(paper, FMINCON, operating_point(paper, "avoidance"))


@pytest.fixture(scope="module")
def fmincon_eq(fmincon_loop):
    return equilibrium(fmincon_loop)


@pytest.fixture(scope="module")
def fmincon_lin(fmincon_loop, fmincon_eq):
    return linearise(fmincon_loop, fmincon_eq.offsets)


@pytest.fixture(scope="module")
def fmincon_analysis(paper):
    return analyse(paper, FMINCON)


# -- equilibrium ------------------------------------------------------------------

def test_ring_radius_closed_form():
    # the square: k_ria * 3 / (2R) = k_rvl (R - d0)
    k_ria, k_rvl, d0 = 24.0777, 0.662946, 1.5
    radius = ring_radius(k_ria, k_rvl, d0, 4)
    assert k_ria * 1.5 / radius == pytest.approx(k_rvl * (radius - d0), rel=1e-12)


def test_fmincon_equilibrium_is_the_closed_form_square(fmincon_eq):
    radius = ring_radius(24.0777, 0.662946, 1.5, 4)
    assert radius == pytest.approx(8.168987234, abs=1e-8)
    assert np.allclose(fmincon_eq.radius, radius, rtol=1e-10)
    # a square: adjacent pairs at R sqrt(2), opposite ones at 2R
    pairs = shape_signature(fmincon_eq.offsets)[4:]
    assert np.allclose(pairs, [radius * np.sqrt(2)] * 4 + [2 * radius] * 2, rtol=1e-10)
    assert fmincon_eq.residual < 1e-12
    assert fmincon_eq.symmetry_names == ["rotation xy"]
    assert fmincon_eq.verdict == "stable"
    # other equilibria found from other starts are saddles; the square is the only stable one
    assert fmincon_eq.unique_stable
    assert all(o["verdict"] == "unstable" for o in fmincon_eq.others)


def test_cruise_equilibrium(paper):
    loop = ClosedLoop(paper, FMINCON, operating_point(paper, "cruise"))
    eq = equilibrium(loop, starts=2)
    assert np.allclose(eq.radius, ring_radius(0.5, 0.5, 1.5, 4), rtol=1e-10)


def test_ga_equilibrium_is_the_stable_square_not_a_saddle(paper):
    # from the symmetric initial formation the root finder reaches a saddle (one agent near
    # the leader); the relaxed start finds the stable square, which is chosen
    loop = ClosedLoop(paper, GA, operating_point(paper, "avoidance"))
    eq = equilibrium(loop, starts=2)
    assert np.allclose(eq.radius, ring_radius(91.9202, 0.824238, 1.5, 4), rtol=1e-10)
    assert eq.verdict == "stable"
    assert not eq.unique and eq.others[0]["verdict"] == "unstable"


def test_no_equilibrium_without_the_ring_spring(paper):
    loop = ClosedLoop(paper, [24.0777, 0.0021, 0.0, 16.8299, 22.0434, 50.8013],
                      operating_point(paper, "avoidance"))
    with pytest.raises(AnalysisError, match="no equilibrium"):
        equilibrium(loop, starts=2)


def test_frozen_obstacle_breaks_the_rotation_symmetry(paper):
    point = operating_point(paper, "avoidance", obstacle_distance=40.0)
    assert point.t == pytest.approx((np.hypot(50, 50) - 40.0) / np.hypot(5, 5), rel=1e-9)
    loop = ClosedLoop(paper, FMINCON, point)
    eq = equilibrium(loop, starts=1)
    assert eq.symmetry_names == []
    lin = linearise(loop, eq.offsets)
    assert lin.sources["obstacle"] == "analytic"
    assert np.all(lin.reduced_poles.real < 0)


def test_obstacle_distance_the_leader_never_reaches(paper):
    with pytest.raises(AnalysisError, match="already within"):
        operating_point(paper, "avoidance", obstacle_distance=500.0)


# -- Jacobians ----------------------------------------------------------------------

def _context(rng, batch=3, agents=4, dim=2, obstacles=True):
    positions = rng.normal(0.0, 6.0, (batch, agents, dim))
    velocities = rng.normal(5.0, 1.0, (batch, agents, dim))
    leader_r = rng.normal(0.0, 1.0, (batch, dim))
    leader_v = rng.normal(5.0, 1.0, (batch, dim))
    center = np.array([30.0, -25.0] + [0.0] * (dim - 2))
    if obstacles:
        offset = positions[..., :2] - center[:2]
        distance = np.linalg.norm(offset, axis=-1)[:, None]
        direction = np.zeros((batch, 1, agents, dim))
        direction[..., :2] = (offset / np.linalg.norm(offset, axis=-1)[..., None])[:, None]
        radii = np.array([20.0])
    else:
        distance, direction, radii = (np.zeros((batch, 0, agents)),
                                      np.zeros((batch, 0, agents, dim)), np.zeros(0))
    return StepContext(0, 0.0, positions, velocities, leader_r, leader_v, distance, direction, radii,
                       np.full(batch, 40.0), np.zeros(batch, dtype=bool)), center


def _numeric(term, ctx, params, center, h=1e-6):
    """Central differences of a term on a StepContext (re-measuring the circle)."""
    batch, agents, dim = ctx.positions.shape
    out = []
    for which in ("positions", "velocities"):
        jac = np.zeros((batch, agents, dim, agents, dim))
        for j in range(agents):
            for k in range(dim):
                values = []
                for sign in (1, -1):
                    r, v = ctx.positions.copy(), ctx.velocities.copy()
                    (r if which == "positions" else v)[:, j, k] += sign * h
                    c, _ = _context(np.random.default_rng(0), batch, agents, dim,
                                    obstacles=ctx.obstacle_distance.shape[1] > 0)
                    c.positions, c.velocities = r, v
                    c.leader_position, c.leader_velocity = ctx.leader_position, ctx.leader_velocity
                    if ctx.obstacle_distance.shape[1]:
                        offset = r[..., :2] - center[:2]
                        c.obstacle_distance = np.linalg.norm(offset, axis=-1)[:, None]
                        c.obstacle_direction = np.zeros_like(ctx.obstacle_direction)
                        c.obstacle_direction[..., :2] = (offset / np.linalg.norm(
                            offset, axis=-1)[..., None])[:, None]
                        c.obstacle_radius = ctx.obstacle_radius
                    values.append(term.acceleration(c, params))
                jac[:, :, :, j, k] = (values[0] - values[1]) / (2 * h)
        out.append(jac)
    return out


TERMS = [
    (InverseDistanceRepulsion(), {}),
    (UnitVectorRepulsion(), {}),
    (VelocityConsensus(), {}),
    (LeaderRingSpring(ring_radius=1.5), {}),
    (LeaderVelocityMatch(), {}),
    (ObstaclePowerRepulsion(reach=30.0, power=4.0), {"reach": True}),
    (ObstaclePowerRepulsion(reach=10.0, power=2.0, measure="surface"), {"reach": True}),
    (LeaderOffsetSpring(offsets=[[0.0, 0.0], [-4.0, 4.0], [-4.0, -4.0], [-8.0, 0.0]],
                        frame="heading"), {}),
]


@pytest.mark.parametrize("term, extra", TERMS, ids=lambda t: getattr(t, "__class__").__name__)
def test_analytic_jacobian_matches_central_differences(term, extra):
    rng = np.random.default_rng(3)
    ctx, center = _context(rng)
    params = {"gain": np.array([0.7, 2.0, 24.0])}
    if extra.get("reach"):
        params["reach"] = np.full(3, term.reach)
    analytic = term.jacobian(ctx, params)
    assert analytic is not None
    numeric = _numeric(term, ctx, params, center)
    for a, n in zip(analytic, numeric):
        assert a.shape == (3, 4, 2, 4, 2)
        assert np.allclose(a, n, rtol=1e-5, atol=1e-7 * max(1.0, np.abs(n).max()))


def test_obstacle_jacobian_declines_geometries_it_does_not_know():
    rng = np.random.default_rng(4)
    term = ObstaclePowerRepulsion(reach=30.0, power=4.0)
    params = {"gain": np.ones(3), "reach": np.full(3, 30.0)}
    ctx3, _ = _context(rng, dim=3)                         # a 3-D cylinder
    assert term.jacobian(ctx3, params) is None
    ctx, _ = _context(rng)
    ctx.obstacle_distance = ctx.obstacle_distance + rng.normal(0, 1, ctx.obstacle_distance.shape)
    assert term.jacobian(ctx, params) is None              # agents see different cores
    empty, _ = _context(rng, obstacles=False)
    d_r, d_v = term.jacobian(empty, params)
    assert not d_r.any() and not d_v.any()


def test_closed_loop_jacobian_analytic_against_numeric(fmincon_loop, fmincon_eq):
    rho = fmincon_eq.offsets[None]
    w = np.random.default_rng(0).normal(0, 0.3, rho.shape)
    analytic = fmincon_loop.jacobian(rho, w, numeric=False)
    numeric = fmincon_loop.jacobian(rho, w, numeric=True)
    assert set(fmincon_loop.sources.values()) == {"numeric"}
    for a, n in zip(analytic, numeric):
        assert np.allclose(a, n, rtol=1e-6, atol=1e-8)


class _NoJacobianRepulsion(InverseDistanceRepulsion):
    """A plug-in without an analytic derivative: numerical differentiation takes over."""

    def jacobian(self, ctx, params):
        return None


def test_a_term_without_jacobian_is_differentiated_numerically(fmincon_lin):
    scenario = formation.load_scenario("paper")          # a fresh copy: its model is changed
    scenario.model.terms["inter_agent_repulsion"] = _NoJacobianRepulsion()
    loop = ClosedLoop(scenario, FMINCON, operating_point(scenario, "avoidance"))
    eq = equilibrium(loop, starts=1)
    lin = linearise(loop, eq.offsets)
    assert lin.sources["inter_agent_repulsion"] == "numeric"
    assert lin.sources["leader_spring"] == "analytic"
    ours = np.sort_complex(lin.reduced_poles)
    assert np.allclose(ours, np.sort_complex(fmincon_lin.reduced_poles), atol=1e-6)


# -- linearisation ------------------------------------------------------------------

def test_poles_match_control_linearize_of_the_nlsys(fmincon_loop, fmincon_eq, fmincon_lin):
    assert linearize_check(fmincon_loop, fmincon_eq.offsets, fmincon_lin) < 1e-6


def test_rotation_mode_is_neutral_not_unstable(fmincon_lin):
    labels = [m.label for m in fmincon_lin.modes]
    assert labels.count("rotation xy") == 1
    rotation = fmincon_lin.modes[labels.index("rotation xy")]
    assert abs(rotation.pole) < 1e-9
    # its partner: the turning rate decays at k_vvl + 4 k_via
    rate = fmincon_lin.modes[labels.index("rotation xy rate")]
    assert rate.pole.real == pytest.approx(-(1.68299 + 4 * 0.00021), rel=1e-9)
    assert len(fmincon_lin.reduced_poles) == 15
    assert fmincon_lin.verdict == "stable" and fmincon_lin.sampled_verdict == "stable"
    assert fmincon_lin.slowest.label == ""
    assert fmincon_lin.slowest_decay_rate == pytest.approx(0.366226, rel=1e-5)


def test_ss_system(fmincon_lin):
    import control

    system = fmincon_lin.ss()
    assert isinstance(system, control.StateSpace)
    assert system.nstates == 16 and system.ninputs == 8
    assert np.allclose(np.sort_complex(system.poles()), np.sort_complex(fmincon_lin.poles))


def test_held_command_instability_is_seen_in_the_sampled_poles(paper):
    loop = ClosedLoop(paper, CHATTERS, operating_point(paper, "avoidance"))
    eq = equilibrium(loop, starts=2)
    lin = linearise(loop, eq.offsets)
    assert lin.verdict == "stable"                # continuous time: damping only grows
    assert lin.sampled_verdict == "unstable"      # as simulated at dt = 0.1 s
    assert np.max(np.abs(lin.sampled_poles)) == pytest.approx(abs(1 - 0.1 * 50.0), rel=1e-3)


def test_margins(fmincon_lin):
    margins = loop_margins(fmincon_lin)
    assert margins["channel"] == "u1_x"
    assert margins["gain_margin"] == np.inf
    assert 60.0 < margins["phase_margin"] < 90.0
    assert margins["stability_margin"] > 0.9


# -- settling prediction --------------------------------------------------------------

def test_fmincon_analysis(fmincon_analysis):
    out = fmincon_analysis.to_dict()
    for key in ("stable", "equilibrium", "poles", "damping", "slowest_decay_rate",
                "predicted_settling_time", "simulated_settling_time"):
        assert key in out
    assert out["stable"] is True
    assert out["closed_form_radius"] == pytest.approx(8.168987234, abs=1e-8)
    assert out["linearize_max_pole_difference"] < 1e-6
    settling = fmincon_analysis.settling
    assert settling.fade_time == pytest.approx(25.9)
    assert settling.simulated == pytest.approx(10.9)
    assert settling.simulated_stop == pytest.approx(10.9)   # the paper's metric stops at the first dip
    assert abs(settling.ratio - 1.0) < 0.2
    json.dumps(out, allow_nan=True)


@pytest.mark.parametrize("design", [GA, INITIAL], ids=["ga", "initial"])
def test_settling_prediction_within_20_percent(paper, design):
    result = analyse(paper, design, starts=2, check=False, margins=False)
    s = result.settling
    assert s.predicted is not None and s.simulated is not None
    assert abs(s.predicted / s.simulated - 1.0) < 0.2


# -- pre-filter -------------------------------------------------------------------------

def test_prefilter(paper, references):
    pre = StabilityPrefilter(paper)
    designs = np.vstack([references, [CHATTERS]])
    unstable = pre.unstable(designs)
    assert unstable.tolist() == [False, False, False, True]
    assert pre.last["spectral_radius"][3] > 1.0
    assert np.all(pre.last["max_real"] < 0)
    assert (pre.checked, pre.rejected) == (4, 1)
    assert not StabilityPrefilter(paper, sampled=False).unstable(designs).any()


# -- command line ----------------------------------------------------------------------

def test_cli_json(capsys):
    code = main(["analyze", "paper", "--design", ",".join(map(str, FMINCON)), "--json",
                 "--no-settling", "--starts", "2"])
    assert code == 0
    out = json.loads(capsys.readouterr().out)
    assert out["stable"] is True
    assert len(out["poles"]) == 16 and all(len(p) == 2 for p in out["poles"])
    assert np.allclose(np.linalg.norm(out["equilibrium"], axis=1), 8.168987234, rtol=1e-9)
    assert out["predicted_settling_time"] is None


def test_cli_table_and_plots(tmp_path, capsys):
    code = main(["analyze", "--design", ",".join(map(str, GA)), "--no-settling", "--starts", "2",
                 "--out", str(tmp_path), "--locus-gain", "x3"])
    assert code == 0
    text = capsys.readouterr().out
    assert "closed form 13.7055 m" in text and "rotation xy" in text
    for name in ("analysis.json", "pole_map.png", "root_locus.png"):
        assert (tmp_path / name).stat().st_size > 0
    saved = json.loads((tmp_path / "analysis.json").read_text())
    assert saved["root_locus"]["variable"] == "x3"


@pytest.mark.parametrize("args, message", [
    (["--mode", "landing"], "--mode: expected one of cruise, avoidance"),
    (["--locus-gain", "x6"], "which no controller term reads"),
    (["--design", "1,2"], "expected 6 values"),
    (["--obstacle-distance", "500"], "already within 500 m"),
])
def test_cli_errors(args, message, capsys):
    assert main(["analyze", "paper", "--no-settling", *args]) == 2
    err = capsys.readouterr().err
    assert message in err and len(err.strip().splitlines()) == 1


def test_heavy_imports_stay_lazy(tmp_path):
    code = ("import sys, formation.analysis, formation.analysis.report, formation.cli.analyze; "
            "print(any(m in sys.modules for m in ('control', 'scipy', 'matplotlib')))")
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True,
                            cwd=tmp_path)  # outside the checkout, whose formation/ would shadow the install
    assert result.stdout.strip() == "False"


def test_symmetry_detection_rotation_and_translation():
    from formation.analysis.symmetry import symmetries

    offsets = np.array([[1.0, 0.0], [0.0, 1.0], [-1.0, 0.0], [0.0, -1.0]])
    laplacian = np.kron(4 * np.eye(4) - np.ones((4, 4)), np.eye(2))   # ties agents to each other only
    names, basis = symmetries(offsets, -laplacian)
    assert names == ["translation x", "translation y"]
    assert basis.shape == (8, 2)
    names, _ = symmetries(offsets, -np.eye(8))                          # ties each to the leader
    assert names == []


def test_cli_json_with_settling(capsys):
    code = main(["analyze", "--design", ",".join(map(str, GA)), "--json", "--starts", "2"])
    assert code == 0
    out = json.loads(capsys.readouterr().out)
    assert out["predicted_settling_time"] == pytest.approx(5.2)
    assert out["simulated_settling_time"] == pytest.approx(4.6)
    assert out["settling"]["fade_time"] == pytest.approx(30.1)
    assert out["slowest_decay_rate"] == pytest.approx(0.34087, rel=1e-4)


def test_the_pole_table_shows_each_distinct_pole_once_with_its_multiplicity():
    """16 poles: a double real pole, two complex pairs (one repeated), singles; every pole is
    accounted for once, a pair on one row, a repeat as xN (issue 29: 13 rows for 16 poles)."""
    from formation.analysis.linearise import Mode
    from formation.analysis.report import _distinct_modes, _pole_text

    poles = ([-0.628, -0.628 * (1 + 1e-12)] + [-1.0 + 2.0j, -1.0 - 2.0j] * 2
             + [-0.5 + 0.1j, -0.5 - 0.1j] + [-2.0, -3.0, -4.0, -5.0, -6.0, -7.0, -8.0, -9.0])
    modes = [Mode(complex(p), 0.5, abs(p)) for p in poles]
    shown = _distinct_modes(modes)
    counted = sum(count * (2 if abs(m.pole.imag) > 1e-12 else 1) for m, count in shown)
    assert counted == len(poles) == 16
    texts = [(_pole_text(m.pole), count) for m, count in shown]
    assert ("-0.628", 2) in texts and ("-1 ± 2j", 2) in texts and ("-0.5 ± 0.1j", 1) in texts
    assert len(shown) == 11
