"""formation-gusts: the plug-ins pass the toolkit's conformance kit and do what they say.

Run after ``pip install ./examples/formation-gusts`` (the registered-plug-in
and scenario tests need the entry points installed).
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

import formation
import formation.testing
from formation.errors import PluginError
from formation_gusts import ProcrustesShapeError, WindGusts, procrustes_distance

SCENARIO = Path(__file__).resolve().parents[1] / "scenarios" / "gusts.yaml"
SQUARE = [[1.5, 0.0], [-1.5, 0.0], [0.0, 1.5], [0.0, -1.5]]


# -- the contract -------------------------------------------------------------------------

def test_wind_gusts_conforms():
    report = formation.testing.check_plugin(WindGusts)
    assert report.group == "terms" and len(report.configurations) == 2


def test_shape_error_conforms():
    report = formation.testing.check_plugin(ProcrustesShapeError)
    assert report.group == "metrics" and len(report.configurations) == 3


def test_installed_plugins_conform():
    reports = formation.testing.check_registered("terms", "wind-gusts")
    reports.update(formation.testing.check_registered("metrics", "procrustes-shape-error"))
    assert len(reports) == 2


def test_bad_parameters_are_refused_by_name():
    with pytest.raises(PluginError, match="correlation"):
        WindGusts(correlation=1.5)
    with pytest.raises(ValueError, match="period_max"):
        WindGusts(period_min=5.0, period_max=1.0)
    with pytest.raises(PluginError, match="statistic"):
        ProcrustesShapeError(shape=SQUARE, statistic="mean")


# -- wind gusts ---------------------------------------------------------------------------

def gusts(term, t, batch=2, agents=4, dim=2, amplitude=0.05):
    ctx = formation.testing.make_context(0, batch=batch, agents=agents, dim=dim, stage="control")
    ctx.t = t
    return term.acceleration(ctx, {"amplitude": np.full(batch, amplitude)})


def test_gusts_are_seeded_and_deterministic():
    a, b, c = WindGusts(seed=3), WindGusts(seed=3), WindGusts(seed=4)
    assert np.array_equal(gusts(a, 12.3), gusts(b, 12.3))
    assert not np.allclose(gusts(a, 12.3), gusts(c, 12.3))
    out = gusts(a, 12.3)
    assert np.array_equal(out[0], out[1])          # every candidate sees the same wind


def test_gusts_have_the_declared_rms():
    term = WindGusts(amplitude=0.05, components=8, seed=2)
    samples = np.array([term.gust(t, 4, 2) for t in np.arange(0.0, 4000.0, 0.37)])
    rms = math.sqrt(np.mean(samples[100:] ** 2))
    assert rms == pytest.approx(1.0, rel=0.1)      # unit RMS; amplitude scales it


def test_correlation_one_blows_every_agent_alike_and_start_delays():
    term = WindGusts(correlation=1.0, start=10.0, period_min=2.0)
    assert np.all(term.gust(9.9, 4, 2) == 0.0)
    shared = term.gust(25.0, 4, 2)
    assert np.allclose(shared, shared[:1])
    half = term.gust(11.0, 4, 2)                    # half-way up the 2 s ramp
    full = WindGusts(correlation=1.0, start=0.0, period_min=2.0).gust(11.0, 4, 2)
    assert np.allclose(half, 0.5 * full)


def test_gusts_do_not_depend_on_the_batch_size():
    term = WindGusts()
    assert np.array_equal(gusts(term, 7.0, batch=1), gusts(term, 7.0, batch=5)[:1])


# -- shape error ----------------------------------------------------------------------------

def rotation(angle):
    c, s = math.cos(angle), math.sin(angle)
    return np.array([[c, -s], [s, c]])


def test_procrustes_ignores_rotation_but_not_size_or_reflection():
    shape = np.array(SQUARE)
    assert procrustes_distance(shape, shape) == pytest.approx(0.0, abs=1e-12)
    turned = shape @ rotation(0.7).T
    assert procrustes_distance(turned, shape) == pytest.approx(0.0, abs=1e-12)
    assert procrustes_distance(2.0 * shape, shape) == pytest.approx(1.5)   # each agent 1.5 m out
    mirrored = shape * np.array([1.0, -1.0])        # agents 2 and 3 change places: a reflection
    assert procrustes_distance(mirrored, shape) == pytest.approx(math.sqrt(4.5))


def test_procrustes_in_3d_matches_a_brute_force_fit():
    rng = np.random.default_rng(5)
    shape = rng.normal(size=(4, 3))
    offsets = rng.normal(size=(4, 3))
    angles = np.linspace(0.0, 2.0 * math.pi, 61)
    best = np.inf
    for a in angles:                       # brute force over rotations about z, then x, then z
        for b in angles[:31]:
            for c in angles:
                R = _rz(a) @ _rx(b) @ _rz(c)
                best = min(best, math.sqrt(np.mean(np.sum((offsets - shape @ R.T) ** 2, axis=1))))
    assert procrustes_distance(offsets, shape) <= best + 1e-9
    assert procrustes_distance(offsets, shape) == pytest.approx(best, abs=0.05)


def _rz(a):
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def _rx(a):
    c, s = math.cos(a), math.sin(a)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def test_shape_error_statistics_over_a_run():
    run = formation.testing.make_run(1, obstacles=1)
    final, worst = ProcrustesShapeError(shape=SQUARE), ProcrustesShapeError(
        shape=SQUARE, statistic="max-after-passage")
    states = [final.init_state(3), worst.init_state(3)]
    errors = []
    for ctx in run:
        final.update(ctx, {}, states[0], 0.1)
        worst.update(ctx, {}, states[1], 0.1)
        errors.append(procrustes_distance(ctx.leader_offset, np.array(SQUARE)))
    errors = np.array(errors)
    passed = np.array([ctx.leader_passed for ctx in run])
    assert np.array_equal(final.value(states[0]), errors[-1])
    expected = np.array([errors[passed[:, b], b].max() for b in range(3)])
    assert np.allclose(worst.value(states[1]), expected)


# -- the scenario --------------------------------------------------------------------------

def test_the_scenario_runs_with_both_plugins():
    scenario = formation.load_scenario(SCENARIO, {"time.horizon": 20.0})
    result = formation.simulate(scenario)
    assert "shape_error" in result.metrics and result.units["shape_error"] == "m"
    assert result.feasible[0]
    calm = formation.simulate(formation.load_scenario(
        SCENARIO, {"time.horizon": 20.0, "controller.terms.wind.amplitude": 0.0}))
    assert calm.metrics["shape_error"][0] != result.metrics["shape_error"][0]
