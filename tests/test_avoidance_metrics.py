"""Objectives no design variable can game: the avoidance-phase closest pair and the passage clock.

The paper's settling clock starts at the gain switch, whose distance (x6) is
a design variable, and its closest agent pair is reached in the initial
square; the sensible scenarios measure from events of the leader's path,
which is a function of time alone.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

import formation
from formation.engine import numpy_engine as engine
from formation.engine import fast
from formation.engine.backends import CompiledBackend, choose
from formation.plugins.metrics import AvoidanceAgentDistance
from formation.testing import make_run
from formation.testing.contexts import circle, context
from outcomes import assert_identical

needs_numba = pytest.mark.skipif(not fast.available(), reason="numba is not installed")

SENSIBLE = ("paper-sensible", "olfati-vs-paper", "v-formation")
FMINCON = [24.0777, 0.0021, 66.2946, 16.8299, 22.0434, 50.8013]
#: the fmincon design's avoidance gains as effective values (the design's scales applied)
FMINCON_GAINS = {"inter_agent_repulsion": 24.0777, "inter_agent_velocity": 0.00021,
                 "leader_spring": 0.662946, "leader_velocity": 1.68299, "obstacle": 22.0434}
SWITCH_DISTANCES = [20.0, 50.8013, 572.958]     # x6: its lower bound, fmincon's, its upper bound


def two_agents(gap, leader_x):
    """A context of batch 2: agents ``gap[b]`` apart, the leader at ``(leader_x[b], 0)``,
    a circle of radius 5 at the origin."""
    gap = np.asarray(gap, dtype=np.float64)
    leader_r = np.stack([np.asarray(leader_x, dtype=np.float64), np.zeros(2)], axis=1)
    positions = leader_r[:, None, :] + np.stack(
        [np.zeros((2, 2)), np.stack([np.zeros(2), gap], axis=1)], axis=1) + [0.0, 10.0]
    velocities = np.zeros((2, 2, 2))
    return context(0, 0.0, positions, velocities, leader_r, np.zeros((2, 2)),
                   [circle([0.0, 0.0], 5.0)], passed=np.zeros(2, dtype=bool))


def run_metric(metric, contexts):
    state = metric.init_state(contexts[0].batch)
    for ctx in contexts:
        metric.update(ctx, {}, state, 0.1)
    return metric.value(state)


# -- the metric on hand-built contexts ------------------------------------------------

def test_only_steps_after_the_leader_comes_near_count():
    metric = AvoidanceAgentDistance(opens_within=30.0)
    steps = [two_agents([1.0, 1.0], [40.0, 31.0]),    # both far: the 1 m gap is not counted
             two_agents([3.0, 2.5], [20.0, 35.0]),    # candidate 0 opens (20 m), 1 still far
             two_agents([4.0, 6.0], [-40.0, 29.0])]   # 0 stays open though far again; 1 opens
    assert run_metric(metric, steps).tolist() == [3.0, 6.0]


def test_a_window_that_never_opens_is_inf():
    metric = AvoidanceAgentDistance(opens_within=10.0)
    assert run_metric(metric, [two_agents([1.0, 2.0], [40.0, 11.0])]).tolist() == [math.inf] * 2


def test_the_window_is_read_from_the_leader_alone():
    """Same leader, different agents and gain modes: the window opens at the same steps."""
    metric = AvoidanceAgentDistance(opens_within=17.0)   # the leaders come within 15.3-17.6 m
    first, second = make_run(0), make_run(0)
    states = [metric.init_state(3), metric.init_state(3)]
    opened = [[], []]
    rng = np.random.default_rng(1)
    for a, b in zip(first, second):
        b.positions = b.positions + rng.normal(0.0, 3.0, b.positions.shape)
        b.mode = 1 - a.mode
        for run, ctx, state in zip(opened, (a, b), states):
            metric.update(ctx, {}, state, 0.1)
            run.append(state["open"].copy())
    assert np.array_equal(opened[0], opened[1])
    assert not np.any(opened[0][0])
    assert opened[0][-1].tolist() == [True, False, True]


@pytest.mark.parametrize("target, words", [
    ("metrics.avoidance_agent_distance.opens_within", "expected controller.gains"),
    ("settling.trigger", "'trigger' is not a tunable parameter")])
def test_no_design_variable_can_move_the_window_or_the_clock(target, words):
    with pytest.raises(formation.ScenarioError, match=words):
        formation.load_scenario("paper-sensible", overrides={"design[5].sets": target})


# -- the bundled scenarios ------------------------------------------------------------

def test_paper_keeps_the_papers_clock_and_closest_pair():
    paper = formation.load_scenario("paper")
    assert paper.model.settling.name == "paper-settling"
    assert "avoidance_agent_distance" not in [m.result_name for m in paper.model.metrics]


@pytest.mark.parametrize("name", SENSIBLE)
def test_sensible_scenarios_measure_from_the_leaders_path(name):
    scenario = formation.load_scenario(name)
    assert scenario.model.settling.trigger == "obstacle-passed"
    assert "avoidance_agent_distance" in [m.result_name for m in scenario.model.metrics]


def same_trajectory_for_every_switch(name, trigger):
    """paper-sensible flown with the fmincon avoidance gains from the start, so x6 (the
    switch distance) changes nothing but the moment the schedule reports the switch."""
    scenario = formation.load_scenario(name, overrides={
        "controller.gains.cruise": FMINCON_GAINS, "settling.trigger": trigger})
    designs = np.array([FMINCON[:5] + [x6] for x6 in SWITCH_DISTANCES])
    return engine.run(scenario.model, scenario.candidate_params(designs))


def test_the_passage_clock_and_window_do_not_move_with_x6():
    outcome = same_trajectory_for_every_switch("paper-sensible", "obstacle-passed")
    assert outcome.settled.all() and len(set(outcome.steps.tolist())) == 1
    for name in ("settling_time", "avoidance_agent_distance", "min_agent_distance"):
        values = outcome.metrics[name]
        assert np.all(values == values[0]), name


def test_the_gain_switch_clock_moves_with_x6_on_the_same_trajectory():
    """What the passage clock removes: x6 alone shifts the switch-started clock by seconds."""
    outcome = same_trajectory_for_every_switch("paper-sensible", "gain-switch")
    assert len(set(outcome.steps.tolist())) == 1
    settling = outcome.metrics["settling_time"]
    assert np.all(np.diff(settling) > 2.0)


def test_the_papers_closest_pair_is_the_initial_square_and_the_window_sees_more():
    """On paper.yaml the run-long closest pair is reached within 0.3 s for every reference
    design; the avoidance window gives each design a different, larger figure."""
    paper = formation.load_scenario("paper", overrides={
        "metrics": [{"kind": "avoidance-agent-distance", "opens_within": 30.0}]})
    short = formation.load_scenario("paper", overrides={"time.horizon": 0.3})
    designs = np.array([ref["design"] for ref in paper.references])
    whole = choose(paper.model).run(paper.model, paper.candidate_params(designs))
    start = choose(short.model).run(short.model, short.candidate_params(designs))
    assert np.array_equal(whole.metrics["min_agent_distance"], start.metrics["min_agent_distance"])
    window = whole.metrics["avoidance_agent_distance"]
    assert np.all(window > whole.metrics["min_agent_distance"] + 0.5)
    assert len(set(np.round(window, 3).tolist())) == 3


# -- the fast path, bit for bit -------------------------------------------------------

def both(scenario, designs):
    params = scenario.candidate_params(designs)
    return (engine.run(scenario.model, params), CompiledBackend().run(scenario.model, params))


def random_designs(scenario, n, seed):
    rng = np.random.default_rng(seed)
    lower, upper = scenario.design.lower, scenario.design.upper
    return lower + (upper - lower) * rng.random((n, len(lower)))


def windows(opens_within):
    return {"metrics": [{"kind": "avoidance-agent-distance", "opens_within": opens_within}],
            "time.horizon": 120.0}


@needs_numba
@pytest.mark.parametrize("order", ["paper", "standard"])
@pytest.mark.parametrize("opens_within", [0.0, 30.0, 200.0],
                         ids=["never opens", "opens part-way", "open from the start"])
def test_fast_path_is_bit_identical(order, opens_within):
    scenario = formation.load_scenario("paper", overrides={**windows(opens_within),
                                                           "time.order": order})
    designs = np.vstack([[ref["design"] for ref in scenario.references],
                         random_designs(scenario, 8, seed=7)])
    a, b = both(scenario, designs)
    assert_identical(a, b)
    expected_inf = opens_within == 0.0
    assert np.all(np.isinf(b.metrics["avoidance_agent_distance"])) == expected_inf


def three_dimensional(name):
    """``name`` in 3-D: the same initial square and leader in the plane z = 0, the obstacle a
    vertical cylinder, and a small vertical velocity noise."""
    scenario = formation.load_scenario(name)
    tree = scenario.tree
    noise = np.asarray(tree["agents"]["initial"]["velocity_noise"]["values"]).reshape(-1, 2)
    vertical = np.random.default_rng(3).standard_normal((len(noise), 1))
    return formation.load_scenario(name, overrides={
        "agents.dim": 3,
        "agents.initial.positions": [[*p, 0.0] for p in tree["agents"]["initial"]["positions"]],
        "agents.initial.velocity_noise.values": np.hstack([noise, vertical]).ravel().tolist(),
        "leader.start": [*tree["leader"]["start"], 0.0],
        "leader.velocity": [*tree["leader"]["velocity"], 0.0],
        "obstacles[0].center": [*tree["obstacles"][0]["center"], 0.0],
        "time.horizon": 120.0})


@needs_numba
def test_fast_path_is_bit_identical_in_3d():
    scenario = three_dimensional("paper-sensible")
    assert scenario.model.initial_positions.shape[-1] == 3
    designs = np.vstack([[ref["design"] for ref in scenario.references],
                         random_designs(scenario, 8, seed=8)])
    a, b = both(scenario, designs)
    assert_identical(a, b)
    assert np.all(np.isfinite(b.metrics["avoidance_agent_distance"][:3]))
