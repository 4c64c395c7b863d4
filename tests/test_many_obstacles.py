"""The compiled loop beyond its unrolling thresholds (formation.engine.fast.arrange).

Up to ``UNROLL_OBSTACLES`` obstacles each is written out; beyond, obstacles
of one kind and packed layout run in one loop body, their count and places
read at run time, and beyond ``UNROLL_AGENTS`` agents the agent count is
read from the frame. The numbers must stay the numpy engine's bit for bit,
and the generated source must not grow with the counts (one compile serves
every larger layout of a composition).
"""

from __future__ import annotations

import dataclasses
import time

import numpy as np
import pytest

import formation
from formation.engine import fast
from formation.engine.fast import arrange, drivers, generate
from formation.engine.fast.compose import compose, layout_of

needs_numba = pytest.mark.skipif(not fast.available(), reason="numba is not installed")

HORIZON = 200.0          # s: keeps the numpy side short


def cylinders(n: int, seed: int = 0, moving_every: int = 0) -> str:
    """An ``obstacles=[...]`` override: the paper's cylinder, then ``n - 1`` of radii 1-8 m: up
    to six near the path (avoided, or hit; none within 30 m of the start), the others 300-900 m
    off it; every ``moving_every``-th a moving circle."""
    rng = np.random.default_rng(seed)
    items = ["{kind: circle, center: [0.0, 0.0], radius: 20.0}"]
    for k in range(1, n):
        radius = rng.uniform(1.0, 8.0)
        if k <= 6:
            x, y = -50.0, -50.0
            while np.hypot(x + 50.0, y + 50.0) < 30.0 + radius:
                x, y = rng.uniform(-60.0, 240.0, 2)
        else:
            along, across = rng.uniform(-300.0, 300.0), rng.choice([-1, 1]) * rng.uniform(300, 900)
            x, y = (along - across) / np.sqrt(2.0), (along + across) / np.sqrt(2.0)
        if moving_every and k % moving_every == 0:
            items.append(f"{{kind: moving-circle, start: [{x:.3f}, {y:.3f}], "
                         f"velocity: [{rng.uniform(-1, 1):.3f}, {rng.uniform(-1, 1):.3f}], "
                         f"radius: {radius:.3f}}}")
        else:
            items.append(f"{{kind: circle, center: [{x:.3f}, {y:.3f}], radius: {radius:.3f}}}")
    return "obstacles=[" + ", ".join(items) + "]"


def scenario_with(n: int, **kwargs):
    return formation.load_scenario("paper", overrides=[cylinders(n, **kwargs),
                                                       f"time.horizon={HORIZON}"])


def designs(scenario, n: int, seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    lower, upper = scenario.design.lower, scenario.design.upper
    return np.vstack([scenario.design.initial,
                      lower + (upper - lower) * rng.random((n - 1, len(lower)))])


def assert_same(a, b):
    """Two SimulationResults equal bit for bit (every metric, the steps and the outcomes)."""
    assert np.array_equal(a.steps, b.steps)
    assert list(a.failure) == list(b.failure)
    assert np.array_equal(a.settled, b.settled)
    assert a.metrics.keys() == b.metrics.keys()
    for name in a.metrics:
        assert np.array_equal(a.metrics[name], b.metrics[name], equal_nan=True), name
    assert np.array_equal(a.partial, b.partial, equal_nan=True)


def source_of(scenario) -> str:
    slots, problems = compose(scenario.model)
    assert not problems
    return generate.source(slots, scenario.model.order, layout_of(scenario.model))


# -- the arrangement -------------------------------------------------------------

def test_few_obstacles_stay_written_out_and_many_run_in_groups():
    few = scenario_with(arrange.UNROLL_OBSTACLES)
    many = scenario_with(arrange.UNROLL_OBSTACLES + 1, moving_every=3)
    slots, _ = compose(few.model)
    assert not arrange.arrange(slots, layout_of(few.model)).looped
    slots, _ = compose(many.model)
    arranged = arrange.arrange(slots, layout_of(many.model))
    assert arranged.looped and len(arranged.groups) == 2        # circles, moving circles
    places = sorted(p for g in arranged.groups for p in g.places)
    assert places == list(range(len(many.model.obstacles)))
    assert [s.role for s in arranged.slots[:arranged.fixed]].count("obstacle") == 0
    again = arrange.arrange(arranged.slots, layout_of(many.model))
    assert again.key() == arranged.key() and np.array_equal(again.table(), arranged.table())


def test_the_source_does_not_grow_with_the_obstacles():
    sources = {n: source_of(scenario_with(n)) for n in (7, 60, 400)}
    assert sources[7] == sources[60] == sources[400]
    written_out = source_of(scenario_with(1))
    assert len(sources[400].splitlines()) < 1.3 * len(written_out.splitlines())


def test_the_source_does_not_grow_with_the_agents():
    paper = formation.load_scenario("paper")
    slots, _ = compose(paper.model)

    def text(agents):
        layout = dataclasses.replace(layout_of(paper.model), agents=agents)
        return generate.source(slots, "paper", layout)

    big = arrange.UNROLL_AGENTS + 1
    assert text(big) == text(4 * big)
    assert text(arrange.UNROLL_AGENTS) != text(big)


# -- the numbers -----------------------------------------------------------------

@needs_numba
@pytest.mark.parametrize("n", [1, 7, 60])
def test_many_cylinders_of_mixed_radii_are_bit_identical(n):
    scenario = scenario_with(n, seed=n)
    X = designs(scenario, 6, seed=n)
    compiled = formation.simulate(scenario, X, backend="compiled")
    assert_same(compiled, formation.simulate(scenario, X, backend="numpy"))
    if n > 1:       # the obstacles near the path matter: another layout, other numbers
        assert not np.array_equal(compiled.metrics["min_obstacle_distance"],
                                  formation.simulate(scenario_with(1), X).metrics[
                                      "min_obstacle_distance"], equal_nan=True)


@needs_numba
def test_interleaved_kinds_keep_their_places():
    # circles and moving circles in one list: two groups, each writing at its members' places
    scenario = scenario_with(11, seed=5, moving_every=2)
    X = designs(scenario, 4, seed=5)
    assert_same(formation.simulate(scenario, X, backend="compiled"),
                formation.simulate(scenario, X, backend="numpy"))


@needs_numba
def test_layouts_beyond_the_threshold_share_one_loop():
    seven, sixty = scenario_with(7), scenario_with(60)
    assert drivers.loop_for(seven.model)[0] is drivers.loop_for(sixty.model)[0]


@needs_numba
def test_many_agents_read_their_count_at_run_time():
    paper = formation.load_scenario("paper", overrides={"time.horizon": HORIZON})
    count = arrange.UNROLL_AGENTS + 2
    angles = 2.0 * np.pi * np.arange(count) / count
    ring = 3.0 * count / (2.0 * np.pi) * np.stack([np.cos(angles), np.sin(angles)], axis=1)
    model = dataclasses.replace(
        paper.model, initial_positions=paper.model.initial_positions[0] - [1.5, 0.0] + ring,
        initial_velocities=np.repeat(paper.model.initial_velocities[:1], count, axis=0))
    module, _ = drivers.loop_for(model)
    assert module.SHAPE == (None, 2)
    params = paper.candidate_params(designs(paper, 4, seed=2))
    a, b = fast.run(model, params), formation.engine.numpy_engine.run(model, params)
    assert np.array_equal(a.steps, b.steps) and a.failure == b.failure
    for name in a.metrics:
        assert np.array_equal(a.metrics[name], b.metrics[name], equal_nan=True), name
    fewer = dataclasses.replace(model, initial_positions=model.initial_positions[:-1],
                                initial_velocities=model.initial_velocities[:-1])
    assert drivers.loop_for(fewer)[0] is module


@needs_numba
def test_ten_thousand_obstacles_run_in_seconds():
    scenario = scenario_with(60)
    formation.simulate(scenario, scenario.design.initial[None], backend="compiled")  # compiled
    huge = formation.load_scenario("paper", overrides=[cylinders(10_000), "time.horizon=50"])
    start = time.perf_counter()     # the loop of 60 serves 10 000: nothing compiles
    result = formation.simulate(huge, huge.design.initial[None], backend="compiled")
    assert time.perf_counter() - start < 10.0
    assert result.steps[0] > 0


@needs_numba
def test_the_safety_filter_reads_every_grouped_obstacle():
    # the CBF filter reads the obstacle arrays (O, A) and (O, A, D) of every group
    scenario = formation.load_scenario("paper-safe", overrides=[cylinders(9, seed=9),
                                                                f"time.horizon={HORIZON}"])
    X = designs(scenario, 4, seed=9)
    assert_same(formation.simulate(scenario, X, backend="compiled"),
                formation.simulate(scenario, X, backend="numpy"))


@needs_numba
def test_3d_standard_order_with_grouped_fixed_and_moving_obstacles():
    from test_fast import scenario_3d

    rng = np.random.default_rng(3)
    items = []
    for k in range(8):
        x, y, z = rng.uniform(-50.0, 30.0), rng.uniform(-20.0, 30.0), 0.0
        if k % 3 == 2:
            items.append(f"{{kind: moving-circle, start: [{x:.2f}, {y:.2f}, {z}], "
                         f"velocity: [0.5, -0.3, 0.0], radius: {rng.uniform(1, 5):.2f}}}")
        else:
            items.append(f"{{kind: circle, center: [{x:.2f}, {y:.2f}, {z}], "
                         f"radius: {rng.uniform(1, 5):.2f}}}")
    scenario = scenario_3d(["obstacles=[" + ", ".join(items) + "]"])
    X = designs(scenario, 6, seed=3)
    assert_same(formation.simulate(scenario, X, backend="compiled"),
                formation.simulate(scenario, X, backend="numpy"))
