"""Olfati-Saber's flocking terms: the paper's formulas, the contract, and the comparison scenario."""

from __future__ import annotations

import math

import numpy as np
import pytest

import formation
import formation.testing
from formation.interfaces import StepContext
from formation.plugins.obstacles import Circle
from formation.plugins.olfati_saber import (OlfatiSaberAlpha, OlfatiSaberBeta, OlfatiSaberGamma,
                                            action, bump, sigma_1, sigma_norm)


def context(positions, velocities, leader=(0.0, 0.0), leader_velocity=(0.0, 0.0), circles=()):
    r = np.array([positions], dtype=float)
    v = np.array([velocities], dtype=float)
    lr, lv = np.array([leader], dtype=float), np.array([leader_velocity], dtype=float)
    if circles:
        measured = [c.measure(r, 0.0, {}) for c in circles]
        distance = np.stack([m[0] for m in measured], axis=1)
        direction = np.stack([m[1] for m in measured], axis=1)
        radii = np.array([c.radius for c in circles])
    else:
        distance, direction, radii = np.zeros((1, 0, len(r[0]))), np.zeros((1, 0, *r.shape[1:])), np.zeros(0)
    ctx = StepContext(0, 0.0, r, v, lr, lv, distance, direction, radii, np.full(1, np.inf),
                      np.zeros(1, dtype=bool))
    ctx.mode = np.zeros(1, dtype=np.int64)
    return ctx


def gains(c1, c2, **tunables):
    return {"c1": np.array([c1]), "c2": np.array([c2]), **{k: np.array([v]) for k, v in tunables.items()}}


def test_building_blocks_match_the_paper():
    assert sigma_norm(np.array(0.0), 0.1) == 0.0
    assert sigma_norm(np.array(9.0), 0.1) == pytest.approx((math.sqrt(1.9) - 1.0) / 0.1)
    assert bump(np.array(0.1), 0.2) == 1.0 and bump(np.array(1.5), 0.2) == 0.0
    assert bump(np.array(0.6), 0.2) == pytest.approx(0.5)      # half-way down the cosine
    assert bump(np.array(np.inf), 0.2) == 0.0
    assert action(np.array(0.0), 5.0, 5.0) == pytest.approx(0.0)
    assert action(np.array(0.0), 2.0, 8.0) == pytest.approx(0.0)  # c makes phi(0) = 0 for a != b
    assert action(np.array(1e9), 2.0, 8.0) == pytest.approx(2.0)  # attraction bounded by a
    assert action(np.array(-1e9), 2.0, 8.0) == pytest.approx(-8.0)  # repulsion bounded by b
    assert sigma_1(np.array(3.0)) == pytest.approx(3.0 / math.sqrt(10.0))


@pytest.mark.parametrize("cls", [OlfatiSaberAlpha, OlfatiSaberBeta, OlfatiSaberGamma])
def test_terms_pass_the_conformance_kit(cls):
    formation.testing.check_plugin(cls)


def test_alpha_is_zero_at_the_spacing_repels_closer_attracts_farther():
    term = OlfatiSaberAlpha()
    still = [[0.0, 0.0], [0.0, 0.0]]
    for gap, sign in ((4.0, 0.0), (3.0, -1.0), (4.5, 1.0)):
        out = term.acceleration(context([[0.0, 0.0], [gap, 0.0]], still), gains(1.0, 0.0, spacing=4.0))
        assert np.all(out[0, :, 1] == 0.0)
        if sign == 0.0:
            assert np.allclose(out, 0.0, atol=1e-12)
        else:
            assert np.sign(out[0, 0, 0]) == sign and out[0, 1, 0] == pytest.approx(-out[0, 0, 0])
    beyond = term.acceleration(context([[0.0, 0.0], [10.0, 0.0]], still), gains(1.0, 1.0, spacing=4.0))
    assert np.all(beyond == 0.0)                     # outside the range r = 1.2 d: no interaction


def test_alpha_consensus_uses_the_adjacency():
    term = OlfatiSaberAlpha()
    ctx = context([[0.0, 0.0], [4.0, 0.0]], [[1.0, 0.0], [0.0, 0.0]])
    out = term.acceleration(ctx, gains(0.0, 2.0, spacing=4.0))
    s = sigma_norm(np.array(16.0), 0.1)
    weight = bump(s / sigma_norm(np.array(4.8**2), 0.1), 0.2)
    assert out[0, 0] == pytest.approx([-2.0 * weight, 0.0])
    assert out[0, 1] == pytest.approx([2.0 * weight, 0.0])


def test_beta_pushes_away_from_the_surface_and_damps_the_approach():
    circle = Circle(center=[0.0, 0.0], radius=10.0)
    term = OlfatiSaberBeta()
    ctx = context([[12.0, 0.0], [30.0, 0.0]], [[0.0, 0.0], [-1.0, 0.0]], circles=(circle,))
    push = term.acceleration(ctx, gains(1.0, 0.0, distance=5.0))
    assert push[0, 0, 0] > 0.0 and push[0, 0, 1] == 0.0     # away from the obstacle
    assert np.all(push[0, 1] == 0.0)                        # 20 m from the surface: out of range
    approach = context([[12.0, 0.0]], [[-1.0, 0.5]], circles=(circle,))
    damp = term.acceleration(approach, gains(0.0, 1.0, distance=5.0))
    # the beta-agent moves with mu times the tangential velocity: the approach is damped,
    # the tangential velocity pulled towards mu * 0.5
    mu = 10.0 / 12.0
    assert damp[0, 0] == pytest.approx([1.0, mu * 0.5 - 0.5])


def test_gamma_is_the_bounded_navigational_feedback():
    term = OlfatiSaberGamma()
    ctx = context([[3.0, 4.0]], [[1.0, 0.0]], leader=(0.0, 0.0), leader_velocity=(0.0, 1.0))
    out = term.acceleration(ctx, gains(2.0, 0.5))
    assert out[0, 0] == pytest.approx(-2.0 * np.array([3.0, 4.0]) / math.sqrt(26.0)
                                      - 0.5 * np.array([1.0, -1.0]))


def test_the_comparison_scenario_holds_the_paper_geometry():
    olfati = formation.load_scenario("olfati-vs-paper")
    paper = formation.load_scenario("paper-sensible")
    for key in ("time", "agents", "leader", "obstacles", "limits", "checks", "settling", "dynamics"):
        assert olfati.tree[key] == paper.tree[key], key
    kinds = {t.name for t in olfati.model.terms.values()}
    assert kinds == {"olfati-saber-alpha", "olfati-saber-beta", "olfati-saber-gamma"}


def test_the_comparison_scenario_starts_as_the_paper_does():
    """A short horizon: the first seconds are feasible, with the paper's initial spacing."""
    scenario = formation.load_scenario("olfati-vs-paper", {"time.horizon": 8.0})
    result = formation.simulate(scenario)
    assert result.feasible[0]
    assert result.min_agent_distance[0] == pytest.approx(1.5 * math.sqrt(2.0))
