"""The batched engine on the paper scenario: published numbers, batching, failures, traces.

Engine semantics are checked on both backends (:mod:`formation.engine.backends`):
the numpy engine (compaction of finished candidates, traces) and the
compiled fast path (when numba is installed); the API tests go through
:func:`formation.simulate` as a user does.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

import formation
from formation.engine import fast
from formation.engine.backends import choose
from formation.engine.numpy_engine import CandidateParams, Model, run
from formation.plugins.metrics import formation_velocity_error

FMINCON = [24.0777, 0.0021, 66.2946, 16.8299, 22.0434, 50.8013]
GA = [91.9202, 1.5019, 82.4238, 14.4036, 34.2422, 409.6430]
NO_OBSTACLE_GAIN = [24.0777, 0.0021, 66.2946, 16.8299, 0.0, 50.8013]     # x5 = 0: hits the obstacle
NO_REPULSION = [0.0, 0.0021, 66.2946, 16.8299, 22.0434, 50.8013]          # x1 = 0: agents collide

ENGINES = ["numpy", pytest.param("compiled", marks=pytest.mark.skipif(
    not fast.available(), reason="numba is not installed"))]


@pytest.fixture(scope="module", params=ENGINES)
def engine(request) -> str:
    return request.param


def simulate(scenario, design=None, engine="numpy", record=False):
    """The engine's Outcome for raw design vectors, on the chosen backend (numpy to record)."""
    params = scenario.candidate_params(scenario.design.as_batch(design))
    if record:
        return run(scenario.model, params, record=True)
    return choose(scenario.model, engine).run(scenario.model, params)


def assert_same_candidate(batch, i, alone, j=0):
    """Candidate ``i`` of ``batch`` and candidate ``j`` of ``alone`` agree exactly, field by field.

    Works on an engine Outcome and on a SimulationResult alike.
    """
    assert batch.metrics.keys() == alone.metrics.keys()
    for name in batch.metrics:
        assert np.array_equal(batch.metrics[name][i], alone.metrics[name][j], equal_nan=True), name
    assert batch.steps[i] == alone.steps[j]
    assert batch.failure[i] == alone.failure[j]
    assert batch.settled[i] == alone.settled[j]
    assert np.array_equal(batch.partial[i], alone.partial[j], equal_nan=True)


@pytest.fixture(scope="module")
def engine_references(paper, references, engine):
    return simulate(paper, references, engine)


@pytest.fixture(scope="module")
def engine_references_alone(paper, references, engine):
    return [simulate(paper, x, engine) for x in references]


# -- the published numbers ------------------------------------------------------

def test_published_settling_times(engine_references):
    assert [round(float(x), 1) for x in engine_references.metrics["settling_time"]] == \
        [141.9, 34.0, 34.7]


def test_published_min_agent_distance(engine_references):
    assert [round(float(x), 4) for x in engine_references.metrics["min_agent_distance"]] == \
        [2.1037, 2.1037, 2.1104]


def test_published_runs_are_feasible_and_settled(engine_references):
    assert engine_references.failure == [None, None, None]
    assert engine_references.settled.all()
    # settling time counts unsettled steps, so it is below the simulated time
    assert np.all(engine_references.metrics["settling_time"] < engine_references.steps * 0.1)


def test_batch_equals_one_by_one_exactly(engine_references, engine_references_alone):
    for i, alone in enumerate(engine_references_alone):
        assert len(alone.steps) == 1
        assert_same_candidate(engine_references, i, alone)


@pytest.mark.skipif(not fast.available(), reason="numba is not installed")
def test_fast_path_agrees_with_numpy(paper, references):
    slow = simulate(paper, references, "numpy")
    quick = simulate(paper, references, "fast")
    assert np.array_equal(slow.metrics["settling_time"], quick.metrics["settling_time"])
    assert np.array_equal(slow.steps, quick.steps)
    assert slow.failure == quick.failure
    for name in slow.metrics:
        assert np.allclose(slow.metrics[name], quick.metrics[name], rtol=1e-9, atol=1e-12), name


# -- the API --------------------------------------------------------------------

def test_api_reproduces_the_published_figures(paper, reference_batch, reference_alone):
    """formation.simulate, as a user calls it, and the scenario's own references."""
    for i, ref in enumerate(paper.references):
        assert round(float(reference_batch.settling_time[i]), 1) == ref["published"]["settling_time"]
        assert round(float(reference_batch.min_agent_distance[i]), 4) == \
            ref["published"]["min_agent_distance"]
        assert_same_candidate(reference_batch, i, reference_alone[i])
    assert reference_batch.feasible.all()
    assert np.array_equal(reference_batch.duration, reference_batch.steps * 0.1)
    assert np.array_equal(reference_batch.design, np.array([r["design"] for r in paper.references]))


def test_design_none_simulates_the_initial_point():
    scenario = formation.load_scenario("paper", overrides={"time.horizon": 20})
    default = formation.simulate(scenario)
    explicit = formation.simulate(scenario, scenario.design.initial)
    assert np.array_equal(default.design, [[20, 30, 50, 20, 30, 50]])
    assert_same_candidate(default, 0, explicit)


def test_result_rows_are_plain_python(reference_batch):
    row = reference_batch.row(1)
    assert row["settling_time"] == pytest.approx(34.0)
    assert row["feasible"] is True and row["failure"] is None and row["settled"] is True
    assert isinstance(row["steps"], int) and row["design"] == pytest.approx(FMINCON)


# -- failures -------------------------------------------------------------------

def test_zero_obstacle_gain_hits_the_obstacle(paper, engine):
    result = simulate(paper, NO_OBSTACLE_GAIN, engine)
    assert result.failure == ["obstacle hit"]
    assert not result.settled[0]
    assert np.isnan(result.metrics["settling_time"][0])
    # the check fires below 1.5 m from the surface; the metric saw that step too
    assert result.metrics["min_obstacle_distance"][0] < 1.5
    assert result.steps[0] < 100
    # every other metric is still reported, and so is the settling time counted so far
    for name, values in result.metrics.items():
        if name != "settling_time":
            assert np.isfinite(values[0]), name
    assert np.isfinite(result.partial[0])


def test_zero_repulsion_makes_agents_collide(paper, engine):
    result = simulate(paper, NO_REPULSION, engine)
    assert result.failure == ["agent collision"]
    assert np.isnan(result.metrics["settling_time"][0])
    assert result.metrics["min_agent_distance"][0] < 2.0


def test_api_reports_infeasible_runs(paper):
    result = formation.simulate(paper, [NO_OBSTACLE_GAIN, FMINCON])
    assert list(result.feasible) == [False, True]
    assert result.failure == ["obstacle hit", None]
    assert np.isnan(result.settling_time[0]) and result.settling_time[1] == pytest.approx(34.0)
    assert result.row(0)["settling_time"] is None


def test_never_settling_run(references, engine):
    scenario = formation.load_scenario("paper", overrides={"time.horizon": 20})
    result = simulate(scenario, references, engine)
    assert np.isnan(result.metrics["settling_time"]).all()
    assert not result.settled.any()
    assert result.failure == [None, None, None]
    assert list(result.steps) == [200, 200, 200]


def test_compaction_one_fails_early_others_continue(paper, engine):
    designs = np.array([NO_OBSTACLE_GAIN, FMINCON, GA, NO_REPULSION])
    batch = simulate(paper, designs, engine)
    assert batch.failure == ["obstacle hit", None, None, "agent collision"]
    assert batch.steps[0] < batch.steps[1] and batch.steps[3] < batch.steps[2]
    for i, design in enumerate(designs):
        assert_same_candidate(batch, i, simulate(paper, design, engine))


def test_duplicate_candidates_in_a_batch_agree(paper, engine):
    result = simulate(paper, [FMINCON, FMINCON], engine)
    assert_same_candidate(result, 0, result, 1)


def test_settling_cap_stops_a_run_early(paper, engine):
    capped = dataclasses.replace(paper.model, settling_cap=10.0)
    params = paper.candidate_params(np.array([FMINCON, GA]))
    outcome = choose(capped, engine).run(capped, params)
    assert not outcome.settled.any()
    assert np.isnan(outcome.metrics["settling_time"]).all()
    assert outcome.failure == [None, None]
    assert np.all(outcome.partial >= 10.0)
    assert np.all(outcome.steps < [369, 348])


# -- step orders, integrators, traces --------------------------------------------

def test_standard_order_runs_and_batches(engine):
    scenario = formation.load_scenario("paper", overrides={"time.order": "standard"})
    assert scenario.model.order == "standard"
    designs = np.array([FMINCON, GA])
    batch = simulate(scenario, designs, engine)
    assert batch.failure == [None, None] and batch.settled.all()
    # not the published figures (those need the paper order), but the same regime
    assert np.all((batch.metrics["settling_time"] > 20.0) & (batch.metrics["settling_time"] < 60.0))
    for i, design in enumerate(designs):
        assert_same_candidate(batch, i, simulate(scenario, design, engine))


def test_recorded_traces_are_consistent(paper):
    designs = np.array([FMINCON, GA])
    result = formation.simulate(paper, designs, record=True)
    plain = simulate(paper, designs, "numpy")
    for i in range(2):
        assert_same_candidate(result, i, plain, i)
    agents, dim = paper.model.initial_positions.shape
    tolerance = paper.model.settling.tolerance
    assert len(result.traces) == 2
    for trace, steps in zip(result.traces, result.steps):
        assert len(trace.time) == steps
        for name in ("positions", "velocities", "acceleration"):
            assert getattr(trace, name).shape == (steps, agents, dim), name
        assert trace.leader_position.shape == trace.leader_velocity.shape == (steps, dim)
        assert trace.mode.shape == trace.error.shape == (steps,)
        assert np.allclose(trace.time, np.arange(steps) * paper.model.dt)
        assert np.array_equal(trace.positions[0], paper.model.initial_positions)
        assert np.array_equal(trace.velocities[0], paper.model.initial_velocities)
        assert np.array_equal(trace.acceleration[0], np.zeros((agents, dim)))   # u_0 = 0
        position, velocity = paper.model.leader.state(float(trace.time[-1]), 1)
        assert np.allclose(trace.leader_position[-1], position[0])
        assert np.allclose(trace.leader_velocity[-1], velocity[0])
        # the error signal is the paper's metric, and the run stopped on its first settled step
        expected = formation_velocity_error(trace.velocities, trace.leader_velocity)
        assert np.array_equal(trace.error, expected)
        assert trace.error[-1] < tolerance
        # the latched schedule: cruise, then avoidance for good
        assert set(np.unique(trace.mode)) <= {0, 1}
        assert np.all(np.diff(trace.mode) >= 0)
        assert np.linalg.norm(trace.acceleration, axis=-1).max() <= 2.0 * (1 + 1e-12)


def test_recorded_failed_run_has_a_trace_up_to_the_failure(paper):
    result = formation.simulate(paper, [NO_OBSTACLE_GAIN, FMINCON], record=True)
    assert [len(t.time) for t in result.traces] == list(result.steps)
    hit = result.traces[0]
    # the last observed step is the one that failed (21.5 m from the centre)
    assert np.linalg.norm(hit.positions[-1], axis=-1).min() < 21.5
    assert np.all(np.linalg.norm(hit.positions[:-1], axis=-1) >= 21.5)


def test_rk4_agrees_with_zoh():
    zoh = formation.load_scenario("paper", overrides={"time.horizon": 20})
    rk4 = formation.load_scenario("paper", overrides={"time.horizon": 20,
                                                      "dynamics.integrator": "rk4"})
    a = formation.simulate(zoh, [FMINCON, GA], record=True)
    b = formation.simulate(rk4, [FMINCON, GA], record=True)
    for x, y in zip(a.traces, b.traces):
        assert np.allclose(x.positions, y.positions, rtol=0, atol=1e-9)
        assert np.allclose(x.velocities, y.velocities, rtol=0, atol=1e-9)


def test_speed_limit_override_is_enforced(references, engine):
    limited = formation.load_scenario("paper", overrides={"limits.max_speed": 10.0,
                                                          "time.horizon": 40})
    result = simulate(limited, references[1:], engine)
    assert np.all(result.metrics["peak_speed"] <= 10.0 * (1 + 1e-12))
    faithful = formation.load_scenario("paper", overrides={"time.horizon": 40})
    # the published model does not limit speed (agents reach 14-19 m/s)
    assert simulate(faithful, references[1:], engine).metrics["peak_speed"].max() > 10.0


# -- the engine's own argument checks ---------------------------------------------

def test_unknown_order_is_refused(paper):
    model = dataclasses.replace(paper.model, order="backwards")
    with pytest.raises(ValueError, match="order must be one of"):
        run(model, paper.candidate_params(paper.design.initial[None, :]))


def test_unknown_backend_is_refused(paper):
    with pytest.raises(ValueError, match="backend: expected one of"):
        choose(paper.model, "gpu")


def test_candidate_params_need_an_array():
    with pytest.raises(ValueError, match="holds no arrays"):
        CandidateParams().batch


def test_initial_conditions_may_differ_per_candidate(paper):
    """A (B, A, D) initial state: candidate i starts where it is told."""
    design = np.array([FMINCON, FMINCON])
    shifted = paper.model.initial_velocities + 0.01
    model: Model = dataclasses.replace(
        paper.model, steps=50,
        initial_velocities=np.stack([paper.model.initial_velocities, shifted]))
    outcome = run(model, paper.candidate_params(design), record=True)
    assert np.array_equal(outcome.traces[0].velocities[0], paper.model.initial_velocities)
    assert np.array_equal(outcome.traces[1].velocities[0], shifted)


def test_what_components_see_matches_the_conformance_kit(paper):
    """Terms see the mode just chosen but no command yet; checks and metrics see both."""
    from formation.interfaces import ControllerTerm, FailureCheck

    seen = {"term": set(), "check": set()}

    class SpyTerm(ControllerTerm):
        def acceleration(self, ctx, params):
            seen["term"].add((ctx.mode is not None, ctx.acceleration is None))
            return np.zeros_like(ctx.positions)

    class SpyCheck(FailureCheck):
        reason = "never"

        def failed(self, ctx):
            seen["check"].add((ctx.mode is not None, ctx.acceleration is not None,
                               ctx.saturated is not None))
            return np.zeros(ctx.batch, dtype=bool)

    for order in ("paper", "standard"):
        model = dataclasses.replace(paper.model, terms={**paper.model.terms, "spy": SpyTerm()},
                                    checks=[*paper.model.checks, SpyCheck()], steps=30, order=order)
        run(model, paper.candidate_params(np.array([FMINCON])))
    assert seen == {"term": {(True, True)}, "check": {(True, True, True)}}
