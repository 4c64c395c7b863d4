"""The compiled fast path (formation.engine.fast) against the numpy engine.

Every bundled scenario, a batch of random designs within the design bounds:
the fast path must give the numpy path's outcome (steps, failures, settled,
every metric to 1e-9, and in fact bit for bit when numpy's power loop could
be reused); results must not depend on the number of threads; a model with
a component that has no kernel must fall back to numpy.

The first call of the fast path in a process loads its kernels from numba's
disk cache (about a second), or compiles them if the cache is stale (10-30 s).
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

import formation
from formation.engine import numpy_engine as engine
from formation.engine import fast
from formation.engine.fast import drivers
from formation.engine.fast.compose import compose
from formation.engine.backends import CompiledBackend, NumpyBackend, choose
from formation.plugins.checks import AgentSeparation, FiniteState
from formation.plugins.schedules import ConstantSchedule, HysteresisDistanceSwitch
from formation.plugins.terms import LeaderVelocityMatch

needs_numba = pytest.mark.skipif(not fast.available(), reason="numba is not installed")

HORIZON = 300.0          # s: keeps the numpy side of the comparison short
BATCH = 32
TOLERANCE = 1e-9


def random_designs(scenario, n, seed=0):
    rng = np.random.default_rng(seed)
    lower, upper = scenario.design.lower, scenario.design.upper
    return lower + (upper - lower) * rng.random((n, len(lower)))


def both(model, params):
    """(numpy outcome, fast outcome) of one model and one batch."""
    return NumpyBackend().run(model, params), CompiledBackend().run(model, params)


def assert_agree(a, b, tolerance=TOLERANCE):
    assert np.array_equal(a.steps, b.steps)
    assert a.failure == b.failure
    assert np.array_equal(a.settled, b.settled)
    assert a.metrics.keys() == b.metrics.keys()
    for name in a.metrics:
        x, y = a.metrics[name], b.metrics[name]
        assert x.dtype == y.dtype == np.float64, name
        assert np.array_equal(np.isnan(x), np.isnan(y)), name
        assert np.allclose(x, y, rtol=0.0, atol=tolerance, equal_nan=True), name
    assert np.allclose(a.partial, b.partial, rtol=0.0, atol=tolerance, equal_nan=True)
    assert b.traces is None


def assert_identical(a, b):
    assert_agree(a, b, tolerance=0.0)
    for name in a.metrics:
        assert np.array_equal(a.metrics[name], b.metrics[name], equal_nan=True), name
    assert np.array_equal(a.partial, b.partial, equal_nan=True)


# -- agreement with the numpy engine ----------------------------------------------

#: bundled scenarios whose components have no kernels (they run on numpy): none
NUMPY_ONLY: set = set()


@needs_numba
def test_every_bundled_scenario_runs_compiled():
    models = {name: formation.load_scenario(name).model for name in formation.bundled_names()}
    assert {name: fast.unsupported(model) for name, model in models.items()
            if not fast.supports(model)} == {}


def test_every_built_in_component_declares_kernels():
    """README's promise: every built-in plug-in but the optimisers runs on the compiled
    backend (the conformance kit checks each one's kernels against its numpy methods)."""
    from formation.registry import GROUPS, registry

    built_in = [(group, entry) for group in GROUPS if group != "optimisers"
                for entry in registry().entries(group) if entry.distribution == "formation-toolkit"]
    assert len(built_in) > 30
    assert [f"{group}: {entry.name}" for group, entry in built_in
            if getattr(entry.load(), "kernels", None) is None] == []


@pytest.fixture(scope="module", params=sorted(set(formation.bundled_names()) - NUMPY_ONLY))
def bundled(request):
    """(scenario, numpy outcome, fast outcome) on random designs, horizon shortened."""
    scenario = formation.load_scenario(request.param, overrides={"time.horizon": HORIZON})
    designs = random_designs(scenario, BATCH, seed=1)
    if scenario.references:
        designs = np.vstack([[ref["design"] for ref in scenario.references], designs])
    params = scenario.candidate_params(designs)
    return scenario, *both(scenario.model, params)


@needs_numba
def test_bundled_scenarios_agree_to_1e9(bundled):
    _, a, b = bundled
    assert_agree(a, b)


@needs_numba
def test_bundled_scenarios_bit_identical(bundled):
    if not fast.power_loop():
        pytest.skip("numpy's power loop could not be reused: the C library's pow differs in the "
                    "last bit on some machines")
    _, a, b = bundled
    assert_identical(a, b)


@needs_numba
def test_bundled_settling_times_equal_in_steps(bundled):
    scenario, a, b = bundled
    dt = scenario.model.dt
    x, y = a.metrics["settling_time"], b.metrics["settling_time"]
    assert np.array_equal(np.round(x / dt), np.round(y / dt), equal_nan=True)


@needs_numba
def test_published_settling_times(paper, references):
    outcome = CompiledBackend().run(paper.model, paper.candidate_params(references))
    assert [round(float(t) / paper.model.dt) for t in outcome.metrics["settling_time"]] == \
        [1419, 340, 347]
    assert outcome.failure == [None, None, None] and outcome.settled.all()
    assert [round(float(d), 4) for d in outcome.metrics["min_agent_distance"]] == \
        [2.1037, 2.1037, 2.1104]


VARIANTS = {
    "rk4 with drag": {"dynamics.integrator": "rk4", "dynamics.drag": 0.05},
    "zoh with drag": {"dynamics.drag": 0.05},
    "unit-vector repulsion": {
        "controller.terms.inter_agent_repulsion.kind": "unit-vector-repulsion"},
    "surface-measured obstacle, p = 2": {"controller.terms.obstacle.measure": "surface",
                                         "controller.terms.obstacle.power": 2.0},
    "no acceleration limit": {"limits.max_acceleration": None},
    "speed limit": {"limits.max_speed": 10.0},
    "standard order": {"time.order": "standard"},
    "hold-band from passage": {"settling": {"kind": "hold-band-settling", "hold": 2.0,
                                            "trigger": "obstacle-passed"}},
}


@needs_numba
@pytest.mark.parametrize("overrides", VARIANTS.values(), ids=VARIANTS.keys())
def test_component_options_agree(overrides):
    scenario = formation.load_scenario("paper", overrides={"time.horizon": 100.0, **overrides})
    assert fast.supports(scenario.model)
    a, b = both(scenario.model, scenario.candidate_params(random_designs(scenario, 8, seed=2)))
    assert_agree(a, b)


def replaced_models(paper):
    model = dataclasses.replace(paper.model, steps=1000)
    rng = np.random.default_rng(5)
    circle = type(model.obstacles[0])
    return {
        "hysteresis schedule": dataclasses.replace(
            model, schedule=HysteresisDistanceSwitch(switch_distance=50.0, hysteresis=5.0)),
        "constant schedule": dataclasses.replace(model, schedule=ConstantSchedule()),
        "settling cap": dataclasses.replace(model, settling_cap=10.0),
        "no obstacles": dataclasses.replace(model, obstacles=[]),
        "two obstacles": dataclasses.replace(
            model, obstacles=[*model.obstacles, circle(center=[30.0, 40.0], radius=5.0)]),
        "checks reversed": dataclasses.replace(model, checks=model.checks[::-1]),
        "per-candidate initial state": dataclasses.replace(
            model, initial_positions=model.initial_positions + rng.normal(0, 0.05, (8, 4, 2)),
            initial_velocities=model.initial_velocities + rng.normal(0, 0.05, (8, 4, 2))),
    }


@needs_numba
@pytest.mark.parametrize("name", ["hysteresis schedule", "constant schedule", "settling cap",
                                  "no obstacles", "two obstacles", "checks reversed",
                                  "per-candidate initial state"])
def test_model_variants_agree(paper, name):
    model = replaced_models(paper)[name]
    a, b = both(model, paper.candidate_params(random_designs(paper, 8, seed=3)))
    assert_agree(a, b)


@needs_numba
def test_one_composition_gets_a_loop_per_agent_count(paper):
    # the loop views its arrays with its layout's shapes written in (frame.layout_shapes):
    # five agents of the paper's composition must not run in the four agents' loop
    four = dataclasses.replace(paper.model, steps=1000)
    fifth = four.initial_positions.mean(axis=0) + np.array([3.0, 3.0])    # 3.4 m from the rest
    five = dataclasses.replace(
        four, initial_positions=np.vstack([four.initial_positions, fifth]),
        initial_velocities=np.vstack([four.initial_velocities, [5.0, 5.0]]))
    params = paper.candidate_params(random_designs(paper, 8, seed=7))
    outcomes = {}
    for agents, model in ((4, four), (5, five)):
        module, _ = drivers.loop_for(model)
        assert module.SHAPE == (agents, 2)
        outcomes[agents] = both(model, params)
        assert_identical(*outcomes[agents])
    assert not np.array_equal(outcomes[4][1].metrics["min_agent_distance"],
                              outcomes[5][1].metrics["min_agent_distance"])


@needs_numba
def test_initial_states_of_another_shape_are_refused(paper, monkeypatch):
    # the loop views its arrays by literal shapes: another shape must never reach it
    four = dataclasses.replace(paper.model, steps=100)
    params = paper.candidate_params(random_designs(paper, 2, seed=8))
    short = dataclasses.replace(four, initial_velocities=four.initial_velocities[:3])
    with pytest.raises(ValueError, match=r"initial velocities of shape \(3, 2\) for positions"):
        fast.run(short, params)
    module, _ = drivers.loop_for(four)
    three = dataclasses.replace(four, initial_positions=four.initial_positions[:3],
                                initial_velocities=four.initial_velocities[:3])
    args = drivers.arguments(three, drivers.loop_for(three)[1], params)
    with pytest.raises(ValueError, match="another shape"):     # the driver itself refuses
        module.run_batch(np.zeros(1, dtype=np.int64), *args, np.empty((2, 8)),
                         np.zeros((2, 3), dtype=np.int64))
    monkeypatch.setattr(drivers, "loop_for", lambda model: (module, compose(model)[0]))
    with pytest.raises(ValueError, match=r"the loop for \(4, 2\)"):
        fast.run(three, params)


@needs_numba
@pytest.mark.parametrize("cap, hold", [(10.0, 5.0), (30.0, 5.0), (None, 1000.0)],
                         ids=["cap 10 s", "cap 30 s", "hold never completes"])
def test_hold_band_cap_and_partial_agree(cap, hold):
    # a run cut short inside the band has a partial value frozen at the band entry
    scenario = formation.load_scenario("paper-sensible", overrides={"time.horizon": 150.0,
                                                                    "settling.hold": hold})
    model = dataclasses.replace(scenario.model, settling_cap=cap)
    designs = np.vstack([[ref["design"] for ref in scenario.references],
                         random_designs(scenario, 8, seed=6)])
    a, b = both(model, scenario.candidate_params(designs))
    assert_agree(a, b)
    assert np.all(np.isfinite(b.partial))


@needs_numba
def test_non_finite_state_is_caught_like_numpy():
    scenario = formation.load_scenario("paper", overrides={"time.horizon": 60.0,
                                                           "limits.max_acceleration": None})
    model = dataclasses.replace(scenario.model, checks=[FiniteState()])
    designs = np.array([[20, 100, 50, 100, 30, 500], [100, 100, 100, 100, 100, 500]], float)
    with np.errstate(all="ignore"):
        a, b = both(model, scenario.candidate_params(designs))
    assert b.failure == ["non-finite state"] * 2
    assert_agree(a, b)


# -- threads ----------------------------------------------------------------------

@needs_numba
def test_results_do_not_depend_on_threads(paper):
    if fast.max_threads() < 2:
        pytest.skip("numba offers a single thread")
    scenario = formation.load_scenario("paper", overrides={"time.horizon": HORIZON})
    params = scenario.candidate_params(random_designs(scenario, 24, seed=4))
    one = fast.run(scenario.model, params, threads=1)
    two = fast.run(scenario.model, params, threads=2)
    for name in one.metrics:
        assert np.array_equal(one.metrics[name], two.metrics[name], equal_nan=True), name
    for field in ("steps", "settled", "partial"):
        assert np.array_equal(getattr(one, field), getattr(two, field), equal_nan=True), field
    assert one.failure == two.failure


@needs_numba
def test_threads_out_of_range(paper, references):
    with pytest.raises(ValueError, match="threads"):
        fast.run(paper.model, paper.candidate_params(references), threads=0)


# -- dispatch and fallback --------------------------------------------------------

class CustomMatch(LeaderVelocityMatch):
    """A third party's subclass that overrides the numpy method: the built-in's kernel no
    longer matches it, so it has none."""

    def acceleration(self, ctx, params):
        return 1.0 * super().acceleration(ctx, params)


class RenamedMatch(LeaderVelocityMatch):
    """A subclass that changes no arithmetic: it keeps the built-in's kernels."""


class StrictSeparation(AgentSeparation):
    reason = "too close"

    def failed(self, ctx):
        return super().failed(ctx)


def with_custom_term(scenario):
    terms = dict(scenario.model.terms)
    terms["leader_velocity"] = CustomMatch()
    return dataclasses.replace(scenario.model, terms=terms)


def test_non_builtin_component_falls_back_to_numpy(paper, references, monkeypatch):
    scenario = formation.load_scenario("paper", overrides={"time.horizon": 60.0})
    model = with_custom_term(scenario)
    assert not fast.supports(model)
    assert any("terms.leader_velocity" in line and "CustomMatch" in line
               for line in fast.unsupported(model))

    def no_fast(*args, **kwargs):
        raise AssertionError("the fast path was used for an unsupported model")

    monkeypatch.setattr(fast, "run", no_fast)
    outcome = choose(model).run(model, scenario.candidate_params(references))   # auto: numpy
    assert outcome.failure == [None, None, None]


def test_a_subclass_that_keeps_the_arithmetic_keeps_the_kernels(paper, references):
    scenario = formation.load_scenario("paper", overrides={"time.horizon": 60.0})
    terms = dict(scenario.model.terms)
    terms["leader_velocity"] = RenamedMatch()
    model = dataclasses.replace(scenario.model, terms=terms)
    assert fast.supports(model)
    params = scenario.candidate_params(references)
    assert_identical(engine.run(model, params), fast.run(model, params))


def test_subclassed_check_has_no_kernel(paper):
    model = dataclasses.replace(paper.model, checks=[StrictSeparation()])
    assert not fast.supports(model)
    assert "checks[0]" in fast.unsupported(model)[0]


def test_compiled_backend_with_unsupported_component_raises(paper, references):
    model = with_custom_term(paper)
    with pytest.raises(ValueError, match="terms.leader_velocity.*CustomMatch"):
        CompiledBackend().run(model, paper.candidate_params(references))
    with pytest.raises(ValueError, match="terms.leader_velocity.*CustomMatch"):
        choose(model, "compiled")


def test_backend_name_is_checked(paper):
    with pytest.raises(ValueError, match="expected one of auto, numpy, compiled"):
        choose(paper.model, "cuda")


@needs_numba
def test_auto_uses_fast_path_unless_told_otherwise(paper, references, monkeypatch):
    scenario = formation.load_scenario("paper", overrides={"time.horizon": 5.0})
    params = scenario.candidate_params(references)
    calls = []
    real = fast.run

    def spy(*args, **kwargs):
        calls.append(1)
        return real(*args, **kwargs)

    monkeypatch.setattr(fast, "run", spy)
    monkeypatch.delenv("FORMATION_ENGINE", raising=False)
    formation.simulate(scenario, references)
    assert calls == [1]
    formation.simulate(scenario, references, record=True)       # recording: numpy
    formation.simulate(scenario, references, backend="numpy")
    engine.run(scenario.model, params)                          # the engine itself is numpy
    monkeypatch.setenv("FORMATION_ENGINE", "numpy")
    formation.simulate(scenario, references)
    assert calls == [1]
    formation.simulate(scenario, references, backend="compiled")  # explicit beats the variable
    assert calls == [1, 1]


@needs_numba
def test_outcome_fields_match_numpy_semantics(paper):
    designs = np.array([[24.0777, 0.0021, 66.2946, 16.8299, 0.0, 50.8013],     # hits the obstacle
                        [0.0, 0.0021, 66.2946, 16.8299, 22.0434, 50.8013],     # agents collide
                        [24.0777, 0.0021, 66.2946, 16.8299, 22.0434, 50.8013]])
    outcome = CompiledBackend().run(paper.model, paper.candidate_params(designs))
    assert isinstance(outcome, engine.Outcome)
    assert outcome.failure == ["obstacle hit", "agent collision", None]
    assert outcome.settled.dtype == bool and list(outcome.settled) == [False, False, True]
    assert outcome.steps.dtype == np.int64
    settling = outcome.metrics["settling_time"]
    assert np.isnan(settling[:2]).all() and round(float(settling[2]), 1) == 34.0
    assert list(outcome.metrics) == [m.result_name for m in paper.model.all_metrics]


def test_without_numba_nothing_is_supported(paper, monkeypatch):
    monkeypatch.setattr(fast, "numba", None)
    assert not fast.supports(paper.model)
    assert "numba" in fast.unsupported(paper.model)[0]


# -- end to end in 3-D: one composition, its options varied through its data ------------

#: 3-D: a waypoints leader that stops at the end (before the runs settle), world-frame slots,
#: drag, a hysteresis schedule and hold-band settling. Integrator, drag and trigger are data
#: of the same kernels, so every variant below runs the one compiled loop.
SCENARIO_3D = """
name: fast-3d
description: 3-D waypoints leader that stops, world-frame slots, drag, hysteresis, hold band.
time: {dt: 0.1, horizon: 60.0, order: standard}
agents:
  count: 4
  dim: 3
  initial:
    frame: leader
    positions: [[3.0, 0.0, 0.0], [-3.0, 0.0, 0.5], [0.0, 3.0, -0.5], [0.0, -3.0, 0.0]]
    velocity_noise:
      scale: 0.2
      values: [0.3, -0.5, 0.1, 0.7, 0.2, -0.4, -0.6, 0.9, 0.05, 0.4, -0.3, -0.8]
dynamics: {kind: double-integrator, integrator: rk4, drag: 0.05}
leader:
  kind: waypoints
  waypoints: [[-60.0, -5.0, 10.0], [0.0, 0.0, 12.0], [40.0, 30.0, 15.0]]
  speed: 5.0
  after_end: stop
obstacles:
  - {kind: circle, center: [-20.0, 6.0, 0.0], radius: 6.0}
controller:
  terms:
    repulsion: {kind: inverse-distance-repulsion}
    consensus: {kind: velocity-consensus}
    slots:
      kind: leader-offset-spring
      frame: world
      offsets: [[3.0, 0.0, 0.0], [-3.0, 0.0, 0.5], [0.0, 3.0, -0.5], [0.0, -3.0, 0.0]]
    match: {kind: leader-velocity-match}
    obstacle: {kind: obstacle-power-repulsion, reach: 12.0, power: 4.0}
  schedule: {kind: hysteresis-distance-switch, hysteresis: 5.0}
  gains:
    cruise: {repulsion: 0.5, consensus: 0.1, slots: 0.5, match: 1.0, obstacle: 0.0}
    avoidance: {}
limits: {kind: norm-clip, max_acceleration: 3.0, max_speed: 12.0}
checks:
  - {kind: agent-separation, min_distance: 1.0}
  - {kind: obstacle-clearance, min_clearance: 0.5}
  - {kind: finite-state}
settling: {kind: hold-band-settling, tolerance: 0.05, hold: 2.0, trigger: gain-switch}
metrics:
  - {kind: min-agent-distance}
  - {kind: avoidance-agent-distance, opens_within: 15.0}
  - {kind: min-obstacle-clearance}
  - {kind: saturated-steps}
  - {kind: peak-speed}
  - {kind: final-leader-distance}
  - {kind: control-effort}
design:
  - {name: k_rep,  sets: controller.gains.avoidance.repulsion, lower: 0, upper: 10, initial: 2.0}
  - {name: k_cons, sets: controller.gains.avoidance.consensus, lower: 0, upper: 1, initial: 0.1}
  - {name: k_slot, sets: controller.gains.avoidance.slots, lower: 0, upper: 2, initial: 0.8}
  - {name: k_vel,  sets: controller.gains.avoidance.match, lower: 0, upper: 3, initial: 1.5}
  - {name: k_obs,  sets: controller.gains.avoidance.obstacle, lower: 0, upper: 20, initial: 8.0}
  - {name: d_sw,   sets: controller.schedule.switch_distance, lower: 5, upper: 40, initial: 20.0}
"""

VARIANTS_3D = {     # name: (overrides, settling cap)
    "rk4 with drag, clock from the gain switch": ({}, None),
    "zoh with drag, clock from the passage": ({"dynamics.integrator": "zoh",
                                               "settling.trigger": "obstacle-passed"}, None),
    "rk4 without drag, clock from the passage, 2 s cap": ({"dynamics.drag": 0.0,
                                                           "settling.trigger": "obstacle-passed"},
                                                          2.0),
}


def scenario_3d(overrides=None):
    from formation.scenario.loading import scenario_from_text

    return scenario_from_text(SCENARIO_3D, "<fast-3d>", overrides)


@needs_numba
@pytest.mark.parametrize("seed, name", list(enumerate(VARIANTS_3D)), ids=list(VARIANTS_3D))
def test_3d_waypoints_stop_world_slots_drag_hysteresis_hold_band_bit_identical(seed, name):
    overrides, cap = VARIANTS_3D[name]
    scenario = scenario_3d(overrides)
    model = dataclasses.replace(scenario.model, settling_cap=cap)
    assert fast.supports(model), fast.unsupported(model)
    designs = np.vstack([scenario.design.initial, random_designs(scenario, 7, seed=10 + seed)])
    a, b = both(model, scenario.candidate_params(designs))
    if fast.power_loop():
        assert_identical(a, b)
    else:                                    # the C library's pow: the last bit may differ
        assert_agree(a, b)
    # the scenario does what it is for: the leader has stopped (at 22 s) before runs end
    _, velocity = model.leader.state(30.0, 1)
    assert np.all(velocity == 0.0)
    if cap is None:
        assert np.sum(a.steps * model.dt > 30.0) >= 4 and np.sum(a.settled) >= 4


class _Doubling:
    """A mixin overriding the numpy method ahead of the built-in in the MRO."""

    def acceleration(self, ctx, params):
        return 2.0 * super().acceleration(ctx, params)


class _DoubledMatch(_Doubling, LeaderVelocityMatch):
    pass


def test_a_mixin_override_loses_the_inherited_kernels():
    from formation.kernels import Layout, NoKernel, TermKernels, resolve

    with pytest.raises(NoKernel, match="overrides acceleration"):
        resolve(_DoubledMatch(), TermKernels, Layout(4, 2, 1, 0.1))
    resolve(LeaderVelocityMatch(), TermKernels, Layout(4, 2, 1, 0.1))   # the built-in keeps them


class _LaterPatched(LeaderVelocityMatch):
    pass


def test_a_method_patched_after_a_first_check_loses_the_kernels(monkeypatch):
    # the class check is remembered per class (every run composes its model): a numpy method
    # patched in later, or kernels taken away, must be seen on the next check
    from formation.kernels import Layout, NoKernel, TermKernels, resolve

    layout = Layout(4, 2, 1, 0.1)
    resolve(_LaterPatched(), TermKernels, layout)
    def doubled(self, ctx, params):
        return 2.0 * LeaderVelocityMatch.acceleration(self, ctx, params)

    monkeypatch.setattr(_LaterPatched, "acceleration", doubled, raising=False)
    with pytest.raises(NoKernel, match="overrides acceleration"):
        resolve(_LaterPatched(), TermKernels, layout)
    monkeypatch.undo()
    resolve(_LaterPatched(), TermKernels, layout)
    monkeypatch.setattr(_LaterPatched, "kernels", None, raising=False)
    with pytest.raises(NoKernel, match="has no kernels"):
        resolve(_LaterPatched(), TermKernels, layout)


def test_loop_vectorizer_is_off_only_while_a_loop_compiles():
    import numba
    from numba.core.compiler_lock import global_compiler_lock

    from formation.engine.fast.atomics import scalar_loops

    before = numba.config.LOOP_VECTORIZE
    with pytest.raises(RuntimeError, match="compile failed"):
        with scalar_loops():
            assert numba.config.LOOP_VECTORIZE == 0
            assert global_compiler_lock.is_locked()     # no other thread compiles meanwhile
            raise RuntimeError("compile failed")
    assert numba.config.LOOP_VECTORIZE == before


def test_the_step_loop_compiles_in_a_second_process(paper, tmp_path):
    """The helper process of a first compile (formation.engine.fast.aside) imports the generated
    module and builds its step loop (here: loads it from the cache this session filled); a
    helper that cannot import its file fails without raising here (the loop then compiles
    in this process)."""
    from formation.engine.fast import aside, drivers

    module, _ = drivers.loop_for(paper.model)
    fast.warmup(paper.model)
    helper = aside.start(module)
    aside.finish(helper)
    assert helper.returncode == 0
    broken = aside.start(type("Module", (), {"__file__": str(tmp_path / "loop_missing.py")}))
    aside.finish(broken)
    assert broken.returncode != 0
    assert module.step_address() != 0


def test_a_filled_cache_loads_both_parts_and_starts_no_helper(paper, tmp_path):
    """From a filled cache a new process loads the driver and the step loop (no compile)
    and starts no second process."""
    import subprocess
    import sys

    fast.warmup(paper.model)              # the cache is filled by now
    code = ("import formation\n"
            "from formation import fast\n"
            "from formation.engine.fast import aside, drivers\n"
            "def refuse(module):\n"
            "    raise AssertionError('a helper process was started')\n"
            "aside.start = refuse\n"
            "model = formation.load_scenario('paper').model\n"
            "fast.warmup(model)\n"
            "module, _ = drivers.loop_for(drivers._one_start(model))\n"
            "print(module._STEP[0].cache_hits, sum(module.run_batch.stats.cache_hits.values()))\n")
    # run outside the checkout, whose formation/ would shadow the installed package
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          cwd=tmp_path)
    assert done.returncode == 0, done.stderr
    assert done.stdout.split() == ["1", "1"]
