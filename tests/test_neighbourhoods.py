"""Interaction ranges on the inter-agent terms (issue 24): exact semantics, both engines.

A pair farther apart than a term's ``interaction_range`` contributes exactly zero: the
acceleration is bit for bit that of the swarm without the far agents, a range wider than
every distance is bit for bit the paper's all-to-all term, the compiled loop gives the
numpy engine's numbers, and the ring equilibrium the analysis uses counts only the pairs
within range.
"""

from __future__ import annotations

import numpy as np
import pytest

import formation
from formation.engine.numpy_engine import run
from formation.plugins.terms import InverseDistanceRepulsion, UnitVectorRepulsion, VelocityConsensus
from formation.testing.contexts import context
from cli_runner import assert_refused

TERMS = [InverseDistanceRepulsion, UnitVectorRepulsion, VelocityConsensus]
FMINCON = [24.0777, 0.0021, 66.2946, 16.8299, 22.0434, 50.8013]
RANGED = ["controller.terms.inter_agent_repulsion.interaction_range=2.5",
          "controller.terms.inter_agent_velocity.interaction_range=2.5"]
"""The paper's ring of 1.5 m: neighbours 2.12 m apart stay within 2.5 m, opposite ones (3 m) not."""


def _ctx(positions, velocities):
    positions, velocities = np.asarray(positions, float)[None], np.asarray(velocities, float)[None]
    leader = np.zeros((1, positions.shape[-1]))
    return context(0, 0.0, positions, velocities, leader, leader, [], passed=np.ones(1, bool))


@pytest.mark.parametrize("cls", TERMS)
def test_a_pair_beyond_the_range_contributes_exactly_zero(cls):
    rng = np.random.default_rng(3)
    near = rng.normal(0.0, 1.0, (3, 2))
    far = np.array([[40.0, 0.0], [0.0, -35.0]])
    velocities = rng.normal(0.0, 1.0, (5, 2))
    term = cls(interaction_range=10.0)
    params = {"gain": np.array([1.7])}
    with_far = term.acceleration(_ctx(np.vstack([near, far]), velocities), params)[0, :3]
    without = term.acceleration(_ctx(near, velocities[:3]), params)[0]
    np.testing.assert_array_equal(with_far, without)
    everyone = cls().acceleration(_ctx(np.vstack([near, far]), velocities), params)[0, :3]
    assert not np.array_equal(everyone, without)


@pytest.mark.parametrize("cls", TERMS)
def test_a_range_wider_than_every_distance_is_the_all_to_all_term(cls):
    rng = np.random.default_rng(4)
    ctx = _ctx(rng.normal(0.0, 5.0, (6, 3)), rng.normal(0.0, 1.0, (6, 3)))
    params = {"gain": np.array([0.9])}
    np.testing.assert_array_equal(cls(interaction_range=1e6).acceleration(ctx, params),
                                  cls().acceleration(ctx, params))
    ranged, plain = cls(interaction_range=1e6).jacobian(ctx, params), cls().jacobian(ctx, params)
    for a, b in zip(ranged, plain):
        np.testing.assert_allclose(a, b, rtol=1e-14, atol=1e-15)


@pytest.mark.parametrize("cls", [InverseDistanceRepulsion, UnitVectorRepulsion])
def test_the_ring_equilibrium_counts_the_pairs_within_range(cls):
    """ring_acceleration equals the term's own radial push on a ring of 6 agents, where a
    range of 1.2 R keeps the two neighbours (chord R) and drops the rest (chords 1.73 R, 2 R)."""
    radius, agents = 2.0, 6
    angles = 2.0 * np.pi * np.arange(agents) / agents
    ring = radius * np.stack([np.cos(angles), np.sin(angles)], axis=1)
    term = cls(interaction_range=1.2 * radius)
    params = {"gain": np.array([1.3])}
    push = term.acceleration(_ctx(ring, np.zeros_like(ring)), params)[0]
    radial = np.sum(push * ring / radius, axis=1)
    expected = term.ring_acceleration(np.array([radius]), agents, {"gain": 1.3})
    np.testing.assert_allclose(radial, expected[0], rtol=1e-12)
    assert expected[0] < cls().ring_acceleration(np.array([radius]), agents, {"gain": 1.3})[0]


def test_a_ranged_paper_runs_compiled_bit_identical_to_numpy():
    scenario = formation.load_scenario("paper", overrides=[*RANGED, "time.horizon=80"])
    plain = formation.load_scenario("paper", overrides=["time.horizon=80"])
    batch = scenario.design.as_batch([FMINCON, [20, 30, 50, 20, 30, 50]])
    numpy_run = run(scenario.model, scenario.candidate_params(batch))
    compiled = formation.simulate(scenario, batch, backend="compiled")
    for name, values in numpy_run.metrics.items():
        np.testing.assert_array_equal(compiled.metrics[name], values, err_msg=name)
    assert list(compiled.failure) == list(numpy_run.failure)
    everyone = run(plain.model, plain.candidate_params(batch))
    assert not np.array_equal(everyone.metrics["settling_time"], numpy_run.metrics["settling_time"],
                              equal_nan=True)


@pytest.mark.parametrize("value, message", [("-1", "interaction_range"), ("abc", "interaction_range")])
def test_a_bad_range_is_one_line_naming_the_field(value, message):
    assert_refused(("simulate", "paper", "--set",
                    f"controller.terms.inter_agent_repulsion.interaction_range={value}"), message)


@pytest.mark.parametrize("cls", TERMS)
def test_the_ranged_jacobian_is_the_derivative_of_the_ranged_term(cls):
    """Central differences of the acceleration, away from the range's edge (no pair within
    0.2 m of it), match jacobian() in positions and velocities."""
    rng = np.random.default_rng(8)
    positions = np.array([[0.0, 0.0], [2.0, 0.5], [-1.0, 2.2], [6.0, 6.0], [4.5, 7.0]])
    velocities = rng.normal(0.0, 1.0, positions.shape)
    term, params = cls(interaction_range=3.0), {"gain": np.array([1.1])}
    gaps = np.linalg.norm(positions[:, None] - positions[None], axis=-1)
    assert np.all(np.abs(gaps - 3.0) > 0.2)
    d_r, d_v = term.jacobian(_ctx(positions, velocities), params)
    step = 1e-6
    for which, analytic in ((0, d_r), (1, d_v)):
        numeric = np.zeros_like(analytic[0])
        for j in range(positions.shape[0]):
            for axis in range(2):
                shifted = [positions.copy(), velocities.copy()]
                shifted[which][j, axis] += step
                up = term.acceleration(_ctx(*shifted), params)[0]
                shifted[which][j, axis] -= 2 * step
                down = term.acceleration(_ctx(*shifted), params)[0]
                numeric[:, :, j, axis] = (up - down) / (2 * step)
        np.testing.assert_allclose(analytic[0], numeric, atol=1e-6)


# -- the cell list: an optimisation, never an approximation -------------------------------------

def _kernel_acceleration(term, ctx, gain):
    """The compiled kernels of ``term`` for candidate 0, agent by agent, after its prepare."""
    import importlib

    from formation.kernels import Layout

    spec = type(term).kernels
    paths = spec.paths()
    load = lambda role: getattr(importlib.import_module(paths[role].split(":")[0]),  # noqa: E731
                                paths[role].split(":")[1])
    positions, velocities = ctx.positions[0], ctx.velocities[0]
    packed = term.kernel_pack(Layout(agents=positions.shape[0], dim=positions.shape[1],
                                     obstacles=0, dt=0.1))
    scratch = np.zeros(packed.scratch)
    tune = np.zeros(0)
    load("prepare")(packed.data, tune, positions, scratch)
    args = {"positions": positions, "velocities": velocities, "scratch": scratch}
    out = np.array([load("accelerate")(i, gain, packed.data, tune,
                                       *[args[name] for name in spec.reads])
                    for i in range(positions.shape[0])])
    return out[:, :positions.shape[1]], scratch


@pytest.mark.parametrize("cls", TERMS)
@pytest.mark.parametrize("dim", [2, 3])
def test_the_cell_list_gives_the_numpy_terms_bit_for_bit(cls, dim):
    """300 agents (a cell list is built), a range giving each about eight neighbours, some
    agents piled into one cell and some far away: every agent's acceleration bit for bit."""
    rng = np.random.default_rng(11 + dim)
    count = 300
    side = 37.0 if dim == 2 else 14.0
    positions = rng.uniform(-side, side, (count, dim))
    positions[:20] = rng.normal(0.0, 0.3, (20, dim))         # a crowd in one cell
    positions[-5:] += 1e4                                    # far from everyone
    velocities = rng.normal(0.0, 1.0, (count, dim))
    term = cls(interaction_range=3.4 if dim == 2 else 3.0)
    ctx = _ctx(positions, velocities)
    got, scratch = _kernel_acceleration(term, ctx, 0.8)
    assert scratch[0] == 1.0                                  # the grid was used
    np.testing.assert_array_equal(got, term.acceleration(ctx, {"gain": np.array([0.8])})[0])


def test_a_position_that_is_not_finite_falls_back_to_every_pair():
    rng = np.random.default_rng(5)
    positions = rng.uniform(-40.0, 40.0, (300, 2))
    positions[7, 0] = np.nan
    term = VelocityConsensus(interaction_range=4.0)
    ctx = _ctx(positions, rng.normal(0.0, 1.0, (300, 2)))
    got, scratch = _kernel_acceleration(term, ctx, 1.0)
    assert scratch[0] == 0.0
    np.testing.assert_array_equal(got, term.acceleration(ctx, {"gain": np.array([1.0])})[0])


def test_a_big_ranged_swarm_runs_compiled_bit_identical_to_numpy():
    """289 agents 3 m apart on a grid with the paper's terms limited to 4.5 m (8 neighbours):
    the compiled loop (cell lists for the terms and the closest pair) and the numpy engine
    agree on every metric."""
    import sys
    from pathlib import Path

    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))
    from neighbours import ranged_overrides

    scenario = formation.load_scenario("paper", overrides=[*ranged_overrides(289, 4.5),
                                                           "time.horizon=10"])
    batch = scenario.design.as_batch([FMINCON, [20, 30, 50, 20, 30, 50]])
    numpy_run = run(scenario.model, scenario.candidate_params(batch))
    compiled = formation.simulate(scenario, batch, backend="compiled")
    assert numpy_run.steps.min() > 50
    for name, values in numpy_run.metrics.items():
        np.testing.assert_array_equal(compiled.metrics[name], values, err_msg=name)


@pytest.mark.parametrize("dim", [2, 3])
def test_the_closest_pair_through_the_grid_is_the_all_pairs_minimum(dim):
    """A dense swarm, a sparse one (no two agents in neighbouring cells: every pair visited),
    a clustered one and one with a nan: the least squared distance of the all-pairs loop."""
    from formation.kernels.neighbours import _all_pairs_squared, cell_list_size, closest_squared

    rng = np.random.default_rng(20 + dim)
    dense = rng.uniform(-50.0, 50.0, (400, dim))
    sparse = np.zeros((300, dim))
    sparse[:, 0] = np.arange(300) ** 2 * 10.0           # spacing grows along a line
    clustered = np.vstack([rng.normal(0.0, 0.01, (290, dim)), rng.uniform(-1e5, 1e5, (10, dim))])
    broken = dense.copy()
    broken[3, 0] = np.nan
    work = np.zeros(cell_list_size(400, dim) + 7)
    for r in (dense, sparse, clustered):
        expected = min(float(np.sum((r[i] - r[j]) ** 2)) for i in range(len(r))
                       for j in range(i + 1, len(r)))
        assert closest_squared(r, work, 7, 256) == _all_pairs_squared(r)
        assert closest_squared(r, work, 7, 256) == pytest.approx(expected, rel=1e-12)
    assert np.isnan(closest_squared(broken, work, 7, 256))


# -- a third party's term gets the same neighbour search ----------------------------------------

def test_a_third_party_ranged_term_passes_the_conformance_kit():
    from ranged_cohesion import RangedCohesion

    formation.testing.check_plugin(RangedCohesion, kernels=True)


@pytest.mark.parametrize("dim", [2, 3])
def test_a_third_party_ranged_term_on_the_grid_is_its_numpy_method_bit_for_bit(dim):
    from ranged_cohesion import RangedCohesion

    rng = np.random.default_rng(30 + dim)
    positions = rng.uniform(-40.0 if dim == 2 else -14.0, 40.0 if dim == 2 else 14.0, (320, dim))
    ctx = _ctx(positions, np.zeros_like(positions))
    term = RangedCohesion(radius=3.5)
    got, scratch = _kernel_acceleration(term, ctx, 0.6)
    assert scratch[0] == 1.0
    np.testing.assert_array_equal(got, term.acceleration(ctx, {"gain": np.array([0.6])})[0])
