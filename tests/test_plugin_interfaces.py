"""Interfaces a plug-in author needs next (issue 12): obstacles that move, dynamics and
obstacles with tunable parameters (design variables), terms with per-candidate state.

Each has a built-in example with a kernel: ``moving-circle``, ``double-integrator``'s
``drag`` and the circles' ``radius``, ``leader-ring-integral``. Whole runs are compared on
the numpy and the compiled backend bit for bit; the design path (a value per candidate)
against the static path (the same value written in the scenario).
"""

from __future__ import annotations

import dataclasses
import inspect
import typing

import numpy as np
import pytest
import yaml

import formation
import formation.interfaces as contracts
import formation.testing
from formation.engine import fast
from formation.analysis import analyse
from formation.engine.backends import CompiledBackend, NumpyBackend
from formation.analysis.closedloop import AnalysisError
from formation.figures.canvas import leader_passage
from formation.figures.paths import plot_paths
from formation.kernels import ObstacleKernels
from formation.plugins.dynamics import DoubleIntegrator, hold_coefficients
from formation.plugins.integral_terms import LeaderRingIntegral
from formation.plugins.obstacles import Circle, MovingCircle
from formation.testing import make_context

from cli_runner import run as run_cli
from outcomes import assert_identical

needs_numba = pytest.mark.skipif(not fast.available(), reason="numba is not installed")

HORIZON = 300.0
#: crosses the leader's path: the leader (from (-50, -50) at (5, 5) m/s) and the centre meet
#: at the origin at t = 10 s
MOVING = {"kind": "moving-circle", "start": [40.0, 0.0], "velocity": [-4.0, 0.0], "radius": 10.0}
DRAG = {"name": "drag", "sets": "dynamics.drag", "lower": 0.0, "upper": 0.5, "initial": 0.0}
RADIUS = {"name": "radius", "sets": "obstacles[0].radius", "lower": 5.0, "upper": 15.0,
          "initial": 10.0}
MOVING_PARAMS = {k: v for k, v in MOVING.items() if k != "kind"}
INTEGRAL = {"kind": "leader-ring-integral", "ring_radius": 1.5, "limit": 2.0}


def paper_sensible(overrides=None):
    return formation.load_scenario("paper-sensible",
                                   overrides={"time.horizon": HORIZON, **(overrides or {})})


def with_design(scenario, *extra):
    """``scenario`` with design variables appended (the references' designs with their initial
    values)."""
    tree = scenario.tree
    tree["design"] += list(extra)
    for reference in tree.get("references", []):
        reference["design"] += [v["initial"] for v in extra]
    return formation.scenario.loading.scenario_from_text(yaml.safe_dump(tree))


def designs_of(scenario, extra_columns, seed=0, random=8):
    """The references' design vectors, their last columns set to ``extra_columns``, and
    ``random`` designs drawn within the bounds."""
    rng = np.random.default_rng(seed)
    head = np.array([r["design"] for r in scenario.references], dtype=float)
    head[:, len(head[0]) - len(extra_columns):] = extra_columns
    lower, upper = scenario.design.lower, scenario.design.upper
    return np.vstack([head, lower + (upper - lower) * rng.random((random, len(lower)))])


def outcome(scenario, designs, backend):
    params = scenario.candidate_params(scenario.design.as_batch(designs))
    return (NumpyBackend() if backend == "numpy" else CompiledBackend()).run(scenario.model, params)


# -- obstacles that move ------------------------------------------------------------------

def test_moving_circle_measures_at_the_time_given():
    obstacle = MovingCircle(start=[10.0, 0.0], velocity=[-1.0, 2.0], radius=3.0)
    points = np.array([[[0.0, 20.0], [10.0, 0.0]]])
    own = obstacle.tunable_values({}, 1)
    distance, direction = obstacle.measure(points, 10.0, own)       # the centre is at (0, 20)
    assert np.allclose(distance, [[0.0, np.hypot(10.0, 20.0)]])
    assert np.array_equal(direction[0, 0], [0.0, 0.0])              # no direction at the centre
    start, _ = obstacle.measure(points, 0.0, own)
    assert np.allclose(start, [[np.hypot(10.0, 20.0), 0.0]])
    assert np.array_equal(obstacle.radius_of({"radius": np.array([3.0, 4.5])}, 2), [3.0, 4.5])


#: overtaking from behind: the centre starts 50 m behind the leader (at x = t, 1 m/s) at
#: 2 m/s; crossing: the centre crosses the leader's path (y = 0) at x = 10 m, t = 10 s
OVERTAKING = {"start": [-50.0, 0.0], "velocity": [2.0, 0.0], "radius": 1.0}
CROSSING = {"start": [10.0, 10.0], "velocity": [0.0, -1.0], "radius": 1.0}


@pytest.mark.parametrize("circle, t, expected", [
    (OVERTAKING, 0.0, False), (OVERTAKING, 49.0, False), (OVERTAKING, 60.0, True),
    (CROSSING, 8.0, False), (CROSSING, 12.0, True)])
def test_moving_circle_is_passed_by_the_velocity_relative_to_its_centre(circle, t, expected):
    obstacle = MovingCircle(**circle)
    leader, velocity = np.array([[t, 0.0]]), np.array([[1.0, 0.0]])
    got = obstacle.passed(leader, velocity, t, obstacle.tunable_values({}, 1))
    assert got.tolist() == [expected]


def test_a_fixed_circle_would_count_the_overtaking_obstacle_as_passed():
    """What the relative rule changes: at t = 0 the centre is behind the leader."""
    fixed = Circle(center=[-50.0, 0.0], radius=1.0)
    assert fixed.passed(np.array([[0.0, 0.0]]), np.array([[1.0, 0.0]]), 0.0, {}).tolist() == [True]


def test_moving_circle_conforms_and_its_kernels_match():
    formation.testing.check_plugin(MovingCircle)
    if fast.available():
        report = formation.testing.check_plugin_kernels(MovingCircle)
        assert not report.skipped
        assert any("passed vs passed()" in check for check in report.checks)


def test_an_obstacle_that_moves_without_saying_so_fails_the_kit():
    class Drifting(Circle):
        def measure(self, positions, t, params):
            return super().measure(positions - np.array([0.1 * t] + [0.0] * (positions.shape[-1] - 1)),
                                   t, params)

    with pytest.raises(AssertionError, match="changes with t but Drifting.moves is False"):
        formation.testing.check_plugin(Drifting)


def test_an_obstacle_with_its_own_passage_rule_needs_a_passed_kernel():
    class Lenient(MovingCircle):
        kernels = ObstacleKernels(measure=MovingCircle.kernels.measure,
                                  radius=MovingCircle.kernels.radius)

    scenario = paper_sensible({"obstacles": [MOVING]})
    model = dataclasses.replace(scenario.model, obstacles=[Lenient(**MOVING_PARAMS)])
    assert fast.supports(scenario.model)
    assert any("overrides passed() of Obstacle but its kernels name no passed kernel" in line
               for line in fast.unsupported(model))


def moving_scenario(*extra):
    scenario = paper_sensible({"obstacles": [MOVING]})
    return with_design(scenario, *extra) if extra else scenario


def test_agents_avoid_the_moving_circle():
    scenario = moving_scenario()
    result = formation.simulate(scenario, [r["design"] for r in scenario.references][1:],
                                backend="numpy")
    assert result.failure == [None, None]                       # fmincon, ga: no hit, no collision
    assert np.all(result.metrics["min_obstacle_distance"] > 1.5)
    assert np.all(np.isfinite(result.settling_time))


@needs_numba
def test_moving_circle_runs_compiled_bit_identical_to_numpy():
    scenario = moving_scenario(DRAG, RADIUS)
    assert fast.supports(scenario.model), fast.unsupported(scenario.model)
    designs = designs_of(scenario, [0.0, 10.0], seed=1)
    designs[1, -2] = 0.3                       # fmincon with drag, one candidate of several
    assert_identical(outcome(scenario, designs, "numpy"), outcome(scenario, designs, "compiled"))


def test_recorded_passage_of_a_moving_circle_is_the_engines():
    scenario = moving_scenario()
    fmincon = scenario.references[1]["design"]
    trace = formation.simulate(scenario, fmincon, record=True, backend="numpy").traces[0]
    # the leader and the centre meet at the origin at t = 10 s: the first step past it
    assert leader_passage(trace, scenario.model.obstacles) == pytest.approx(10.1)
    figure = plot_paths(trace, scenario)
    assert figure is not None


# -- tunable dynamics and obstacles ---------------------------------------------------------

def test_design_variables_set_the_drag_and_the_radius_per_candidate():
    scenario = moving_scenario(DRAG, RADIUS)
    assert [v.target.component for v in scenario.design.variables[-2:]] == ["dynamics",
                                                                           "obstacles[0]"]
    assert [v.unit for v in scenario.design.variables[-2:]] == ["1/s", "m"]
    params = scenario.candidate_params(scenario.design.as_batch(
        designs_of(scenario, [0.2, 12.0], random=0)))
    assert params.for_component("dynamics")["drag"].tolist() == [0.2] * 3
    assert params.for_component("obstacles[0]")["radius"].tolist() == [12.0] * 3


@pytest.mark.parametrize("kind", ["moving", "fixed"])
def test_a_design_value_equals_the_same_value_written_in_the_scenario(kind):
    """Per candidate (numpy backend, a batch of mixed values) as in a scenario of its own."""
    base = moving_scenario() if kind == "moving" else paper_sensible()
    written = float(base.model.obstacles[0].radius)           # 10 m moving, 20 m fixed
    scenario = with_design(base, DRAG, RADIUS | {"initial": written, "upper": 25.0})
    extra = np.array([[0.0, written], [0.25, 6.0], [0.5, 22.0]])
    fmincon = np.asarray(base.references[1]["design"])
    designs = np.hstack([np.tile(fmincon, (3, 1)), extra])
    batched = outcome(scenario, designs, "numpy")
    for k, (drag, radius) in enumerate(extra):
        alone = outcome(base.with_overrides({"dynamics.drag": float(drag),
                                             "obstacles[0].radius": float(radius)}),
                        fmincon[None], "numpy")
        assert batched.steps[k] == alone.steps[0]
        assert batched.failure[k] == alone.failure[0]
        for name, values in alone.metrics.items():
            assert np.array_equal(batched.metrics[name][k:k + 1], values, equal_nan=True), name
    assert len(set(batched.metrics["min_obstacle_distance"].tolist())) == 3   # the values matter


def test_with_design_writes_the_drag_and_the_radius():
    scenario = moving_scenario(DRAG, RADIUS)
    tree = scenario.with_design(np.r_[scenario.references[1]["design"][:6], 0.125, 7.5])
    assert tree["dynamics"]["drag"] == 0.125
    assert tree["obstacles"][0]["radius"] == 7.5
    again = formation.scenario.loading.scenario_from_text(yaml.safe_dump(tree))
    assert again.design.initial[-2:].tolist() == [0.125, 7.5]


def test_hold_coefficients_of_a_drag_free_candidate_give_the_drag_free_update():
    decay, phi1, phi2 = hold_coefficients(np.array([0.0, 0.4, 0.0]), 0.1)
    assert decay[0] == 1.0 and phi1[0] == 0.1 and phi2[0] == 0.1 * 0.1 / 2.0
    rng = np.random.default_rng(5)
    r, v, u = (rng.normal(size=(3, 4, 2)) for _ in range(3))
    mixed = DoubleIntegrator().step(r, v, u, 0.1, {"drag": np.array([0.0, 0.4, 0.0])})
    free = DoubleIntegrator().step(r, v, u, 0.1, {"drag": np.zeros(3)})
    dragged = DoubleIntegrator().step(r, v, u, 0.1, {"drag": np.full(3, 0.4)})
    for got, zero, some in zip(mixed, free, dragged):
        assert np.array_equal(got[[0, 2]], zero[[0, 2]])
        assert np.array_equal(got[1], some[1])


def test_the_analysis_linearises_each_designs_own_drag():
    static = paper_sensible({"dynamics.drag": 0.05})
    tuned = with_design(paper_sensible(), DRAG)
    fmincon = static.references[1]["design"]
    ours = analyse(tuned, np.r_[fmincon, 0.05], settling=False, margins=False, starts=2)
    theirs = analyse(static, fmincon, settling=False, margins=False, starts=2)
    assert np.allclose(np.sort_complex(ours.linearisation.poles),
                       np.sort_complex(theirs.linearisation.poles), rtol=0, atol=1e-9)


BAD_TARGETS = [
    ("dynamics.integrator", "'integrator' is not a tunable parameter of double-integrator"),
    ("obstacles[3].radius", "no obstacle 3: the scenario has 1 (obstacles[0] to obstacles[0])"),
    ("obstacles[0].center", "'center' is not a tunable parameter of circle"),
    ("limits.max_speed", "dynamics.PARAM or obstacles[I].PARAM"),
]


@pytest.mark.parametrize("sets, message", BAD_TARGETS, ids=[s for s, _ in BAD_TARGETS])
def test_a_bad_design_target_is_one_line_naming_the_field(tmp_path, sets, message):
    tree = paper_sensible().tree
    tree["design"].append({"name": "bad", "sets": sets, "lower": 1.0, "upper": 2.0, "initial": 1.5})
    path = tmp_path / "bad.yaml"
    path.write_text(yaml.safe_dump(tree))
    code, out, err = run_cli("simulate", str(path))
    assert code == 2
    lines = err.strip().splitlines()
    assert len(lines) == 1 and "design[6].sets" in lines[0] and message in lines[0], err


def test_plugins_command_names_the_new_design_targets():
    for name, line in (("double-integrator", "design sets: dynamics.drag"),
                       ("moving-circle", "design sets: obstacles[i].radius"),
                       ("circle", "design sets: obstacles[i].radius"),
                       ("leader-ring-integral",
                        "design sets: controller.terms.leader_ring_integral.limit")):
        code, out, _ = run_cli("plugins", name)
        assert code == 0 and line in out, name


def test_the_dynamics_of_a_scenario_with_a_safety_filter_are_no_design_variable():
    with pytest.raises(formation.ScenarioError, match="safety filter"):
        with_design(formation.load_scenario("paper-safe"), DRAG)


# -- terms with per-candidate state -----------------------------------------------------------

def test_the_integral_is_clamped_by_its_limit():
    term = LeaderRingIntegral(ring_radius=1.5, limit=0.5)
    ctx = make_context(0, stage="control")
    state = term.init_state(ctx.batch)
    params = {"gain": np.full(ctx.batch, 0.1), "limit": np.full(ctx.batch, 0.5)}
    expected = np.zeros(ctx.leader_distance.shape)
    for _ in range(60):
        push = term.acceleration(ctx, params, state, 0.1)
        expected = np.clip(expected + (ctx.leader_distance - 1.5) * 0.1, -0.5, 0.5)
        assert np.array_equal(state["integral"], expected)
    assert np.all(state["integral"] == 0.5)                   # every agent is outside the ring
    unit = ctx.leader_offset / ctx.leader_distance[..., None]
    assert np.allclose(push, -0.1 * 0.5 * unit)


def test_leader_ring_integral_conforms_and_its_kernels_match():
    formation.testing.check_plugin(LeaderRingIntegral)
    if fast.available():
        report = formation.testing.check_plugin_kernels(LeaderRingIntegral)
        assert not report.skipped
        assert any("state kept" in check for check in report.checks)


def integral_scenario():
    """paper-sensible with the integral term; its avoidance gain, limit and the radius designed."""
    scenario = paper_sensible()
    tree = scenario.tree
    tree["controller"]["terms"]["ring_integral"] = {k: v for k, v in INTEGRAL.items()
                                                    if k != "limit"}   # the design sets it
    tree["controller"]["gains"]["cruise"]["ring_integral"] = 0.0
    tree["controller"]["gains"]["avoidance"]["ring_integral"] = 0.01   # the design's initial ki
    scenario = formation.scenario.loading.scenario_from_text(yaml.safe_dump(tree))
    return with_design(scenario, {"name": "ki", "sets": "controller.gains.avoidance.ring_integral",
                                  "lower": 0.0, "upper": 0.05, "initial": 0.01},
                       {"name": "windup", "sets": "controller.terms.ring_integral.limit",
                        "lower": 0.0, "upper": 5.0, "initial": 2.0},
                       RADIUS | {"initial": 20.0, "upper": 25.0})


@needs_numba
def test_integral_term_runs_compiled_bit_identical_to_numpy():
    scenario = integral_scenario()
    assert fast.supports(scenario.model), fast.unsupported(scenario.model)
    designs = designs_of(scenario, [0.02, 1.0, 20.0], seed=2)
    assert_identical(outcome(scenario, designs, "numpy"), outcome(scenario, designs, "compiled"))


def test_integral_term_state_is_compacted_with_the_batch():
    """Candidates that stop early leave the others' numbers alone (numpy backend)."""
    scenario = integral_scenario()
    designs = designs_of(scenario, [0.02, 1.0, 20.0], seed=3, random=4)
    batched = outcome(scenario, designs, "numpy")
    assert len(set(batched.steps.tolist())) > 1              # some stop before others
    for k in range(len(designs)):
        alone = outcome(scenario, designs[k:k + 1], "numpy")
        assert batched.steps[k] == alone.steps[0]
        for name, values in alone.metrics.items():
            assert np.array_equal(batched.metrics[name][k:k + 1], values, equal_nan=True), name


def test_the_integral_pulls_the_ring_in_to_its_radius():
    """Without obstacles (cruise gains), the spring alone leaves the agents 2.19 m from the
    leader, held out by their mutual repulsion; with the integral they end on its 1.5 m ring."""
    tree = paper_sensible().tree
    tree["obstacles"] = []
    tree["controller"]["terms"]["ring_integral"] = INTEGRAL | {"limit": 20.0}
    tree["controller"]["gains"]["cruise"]["ring_integral"] = 0.05
    tree["controller"]["gains"]["avoidance"]["ring_integral"] = 0.05
    tree["time"]["horizon"] = 600.0
    tree["settling"]["hold"] = 200.0         # the run goes on while the integral works
    scenario = formation.scenario.loading.scenario_from_text(yaml.safe_dump(tree))
    fmincon = scenario.references[1]["design"]
    distance = {}
    for ki in (0.0, 0.05):
        result = formation.simulate(
            scenario.with_overrides({"controller.gains.cruise.ring_integral": ki}), fmincon,
            backend="numpy")
        assert result.failure == [None] and np.isfinite(result.settling_time[0])
        distance[ki] = float(result.metrics["final_leader_distance"][0])
    assert distance[0.0] == pytest.approx(2.186, abs=1e-3)
    assert distance[0.05] == pytest.approx(1.5, abs=1e-4)


def test_the_analysis_refuses_a_stateful_term():
    scenario = integral_scenario()
    with pytest.raises(AnalysisError, match="controller.terms.ring_integral: leader-ring-integral "
                                            "keeps per-candidate state"):
        analyse(scenario, scenario.design.initial, settling=False, margins=False, starts=2)


# -- the contracts as a plug-in author's tools see them ------------------------------

@pytest.mark.parametrize("name", [n for n in contracts.__all__ if n != "Params"])
def test_every_contract_has_its_source_and_resolvable_annotations(name):
    # IDEs, Sphinx and type checkers at run time (typeguard, pydantic) read these
    contract = getattr(contracts, name)
    assert f"{'class' if inspect.isclass(contract) else 'def'} {name}" in inspect.getsource(contract)
    typing.get_type_hints(contract)
    if inspect.isclass(contract):
        for method in vars(contract).values():
            if inspect.isfunction(method):
                typing.get_type_hints(method)
