"""Built-in plug-ins against hand-computed values on tiny configurations."""

from __future__ import annotations

import math

import numpy as np
import pytest

from formation.interfaces import StepContext
from formation.plugins.checks import AgentSeparation, FiniteState, ObstacleClearance
from formation.plugins.dynamics import DoubleIntegrator
from formation.plugins.formation_terms import LeaderOffsetSpring
from formation.plugins.leaders import ConstantVelocityLeader, WaypointLeader
from formation.plugins.limits import NormClip
from formation.plugins.metrics import (ControlEffort, HoldBandSettling, MinAgentDistance,
                                       MinObstacleClearance, PaperSettling, PeakSpeed,
                                       SaturatedSteps, formation_velocity_error)
from formation.plugins.obstacles import Circle
from formation.plugins.schedules import (ConstantSchedule, HysteresisDistanceSwitch,
                                         LatchedDistanceSwitch)
from formation.plugins.terms import (InverseDistanceRepulsion, LeaderRingSpring,
                                     LeaderVelocityMatch, ObstaclePowerRepulsion,
                                     UnitVectorRepulsion, VelocityConsensus)

# Two agents: r1 = (0, 0), r2 = (3, 4) (5 m apart); v1 = (1, 0), v2 = (0, 2);
# the leader at (0, -2) flying (1, 1); one circle of radius 2 centred at (10, 0).
R = np.array([[[0.0, 0.0], [3.0, 4.0]]])
V = np.array([[[1.0, 0.0], [0.0, 2.0]]])
LEADER_R = np.array([[0.0, -2.0]])
LEADER_V = np.array([[1.0, 1.0]])
CIRCLE = Circle(center=[10.0, 0.0], radius=2.0)


def context(positions=R, velocities=V, leader_r=LEADER_R, leader_v=LEADER_V, obstacles=(CIRCLE,),
            step=0, dt=0.1, passed=False, mode=None, acceleration=None, saturated=None):
    """A StepContext built the way the engine builds one."""
    positions = np.asarray(positions, dtype=float)
    batch, agents, dim = positions.shape
    leader_r = np.broadcast_to(np.asarray(leader_r, dtype=float), (batch, dim))
    leader_v = np.broadcast_to(np.asarray(leader_v, dtype=float), (batch, dim))
    if obstacles:
        measured = [o.measure(positions, step * dt, {}) for o in obstacles]
        distance = np.stack([m[0] for m in measured], axis=1)
        direction = np.stack([m[1] for m in measured], axis=1)
        leader_distance = np.min([o.measure(leader_r[:, None, :], step * dt, {})[0][:, 0]
                                  for o in obstacles], axis=0)
    else:
        distance, direction = np.zeros((batch, 0, agents)), np.zeros((batch, 0, agents, dim))
        leader_distance = np.full(batch, np.inf)
    radii = np.array([o.radius for o in obstacles], dtype=float)
    ctx = StepContext(step, step * dt, positions, np.asarray(velocities, dtype=float), leader_r,
                      leader_v, distance, direction, radii, np.broadcast_to(leader_distance, (batch,)),
                      np.broadcast_to(np.asarray(passed), (batch,)))
    ctx.mode = None if mode is None else np.broadcast_to(np.asarray(mode, dtype=np.int64), (batch,))
    ctx.acceleration = acceleration if acceleration is not None else np.zeros_like(positions)
    ctx.saturated = saturated if saturated is not None else np.zeros((batch, agents), dtype=bool)
    return ctx


def gains(*values):
    return {"gain": np.array(values, dtype=float)}


# -- controller terms ---------------------------------------------------------------

def test_inverse_distance_repulsion():
    out = InverseDistanceRepulsion().acceleration(context(), gains(2.0))
    # gain * (r_i - r_j) / |r_i - r_j|^2
    assert np.allclose(out[0], [[-6 / 25, -8 / 25], [6 / 25, 8 / 25]], rtol=0, atol=1e-15)


def test_unit_vector_repulsion():
    out = UnitVectorRepulsion().acceleration(context(), gains(2.0))
    assert np.allclose(out[0], [[-1.2, -1.6], [1.2, 1.6]], rtol=0, atol=1e-15)


def test_velocity_consensus():
    out = VelocityConsensus().acceleration(context(), gains(0.5))
    # -gain * sum_j (v_i - v_j): v1 - v2 = (1, -2)
    assert np.allclose(out[0], [[-0.5, 1.0], [0.5, -1.0]], rtol=0, atol=1e-15)


def test_leader_ring_spring():
    out = LeaderRingSpring(ring_radius=1.5).acceleration(context(), gains(2.0))
    # agent 1: offset (0, 2), 2 m from the leader, 0.5 m outside the ring
    assert np.allclose(out[0, 0], [0.0, -2.0 * 0.5])
    # agent 2: offset (3, 6), sqrt(45) m from the leader
    d = math.sqrt(45.0)
    assert np.allclose(out[0, 1], -2.0 * np.array([3.0, 6.0]) / d * (d - 1.5))


def test_leader_velocity_match():
    out = LeaderVelocityMatch().acceleration(context(), gains(0.25))
    # -gain * (v_i - v_vl): (0, -1) and (-1, 1)
    assert np.allclose(out[0], [[0.0, 0.25], [0.25, -0.25]], rtol=0, atol=1e-15)


def test_obstacle_power_repulsion_from_the_centre():
    term = ObstaclePowerRepulsion(reach=30.0, power=4.0)
    out = term.acceleration(context(), {"gain": np.array([2.0]), "reach": np.array([30.0])})
    # agent 1: 10 m from the centre, pushed along (-1, 0) by 2 (30/10)^4
    assert np.allclose(out[0, 0], [-2.0 * 81.0, 0.0])
    d2 = math.hypot(-7.0, 4.0)
    assert np.allclose(out[0, 1], 2.0 * np.array([-7.0, 4.0]) / d2 * (30.0 / d2) ** 4)


def test_obstacle_power_repulsion_from_the_surface_and_two_obstacles():
    term = ObstaclePowerRepulsion(reach=10.0, power=2.0, measure="surface")
    second = Circle(center=[0.0, -10.0], radius=5.0)
    out = term.acceleration(context(obstacles=(CIRCLE, second)),
                            {"gain": np.array([1.0]), "reach": np.array([10.0])})
    # agent 1: 8 m from the first surface along (-1, 0), 5 m from the second along (0, 1)
    assert np.allclose(out[0, 0], [-(10.0 / 8.0) ** 2, (10.0 / 5.0) ** 2])


def test_obstacle_term_without_obstacles_is_zero():
    term = ObstaclePowerRepulsion()
    out = term.acceleration(context(obstacles=()), {"gain": np.array([3.0]), "reach": np.array([30.0])})
    assert np.array_equal(out, np.zeros((1, 2, 2)))


def test_gains_are_per_candidate():
    both = context(positions=np.concatenate([R, R]), velocities=np.concatenate([V, V]))
    out = VelocityConsensus().acceleration(both, gains(0.5, 2.0))
    assert np.allclose(out[1], 4.0 * out[0])


def test_leader_offset_spring_world_and_heading_frames():
    offsets = [[1.0, 0.0], [0.0, 1.0]]
    leader_v = np.array([[0.0, 3.0]])               # heading +y: rotate offsets by 90 degrees
    ctx = context(positions=np.array([[[0.0, -2.0], [0.0, -2.0]]]), leader_v=leader_v)
    world = LeaderOffsetSpring(offsets=offsets).acceleration(ctx, gains(2.0))
    # both agents sit on the leader: pulled towards their slots, -gain * (0 - offset)
    assert np.allclose(world[0], 2.0 * np.array(offsets))
    heading = LeaderOffsetSpring(offsets=offsets, frame="heading").acceleration(ctx, gains(2.0))
    assert np.allclose(heading[0], 2.0 * np.array([[0.0, 1.0], [-1.0, 0.0]]), atol=1e-15)


# -- limits and dynamics ---------------------------------------------------------

def test_norm_clip_keeps_direction():
    clip = NormClip(max_acceleration=2.0)
    u = np.array([[[3.0, 4.0], [0.3, 0.4], [0.0, 0.0]]])
    limited, saturated = clip.limit(u, np.zeros_like(u))
    assert np.allclose(limited[0], [[1.2, 1.6], [0.3, 0.4], [0.0, 0.0]])
    assert saturated.tolist() == [[True, False, False]]
    assert np.array_equal(limited[0, 1:], u[0, 1:])          # unsaturated commands pass unchanged


def test_norm_clip_at_the_limit_is_not_saturated():
    limited, saturated = NormClip(max_acceleration=5.0).limit(np.array([[[3.0, 4.0]]]), None)
    assert not saturated.any() and np.array_equal(limited, [[[3.0, 4.0]]])


def test_norm_clip_without_limits():
    clip = NormClip(max_acceleration=None, max_speed=None)
    u = np.array([[[30.0, 40.0]]])
    limited, saturated = clip.limit(u, u)
    assert np.array_equal(limited, u) and not saturated.any()
    assert np.array_equal(clip.limit_speed(u), u)


def test_speed_clip():
    clip = NormClip(max_speed=5.0)
    v = np.array([[[6.0, 8.0], [1.0, 1.0]]])
    assert np.allclose(clip.limit_speed(v)[0], [[3.0, 4.0], [1.0, 1.0]])


def test_double_integrator_zoh_is_exact():
    r, v, u = np.array([[[1.0, 2.0]]]), np.array([[[3.0, -1.0]]]), np.array([[[0.5, 2.0]]])
    r1, v1 = DoubleIntegrator().step(r, v, u, 0.1, {"drag": np.zeros(1)})
    assert np.allclose(r1, r + v * 0.1 + u * 0.005)
    assert np.allclose(v1, v + u * 0.1)
    r2, v2 = DoubleIntegrator(integrator="rk4").step(r, v, u, 0.1, {"drag": np.zeros(1)})
    assert np.allclose(r2, r1, rtol=0, atol=1e-15) and np.allclose(v2, v1, rtol=0, atol=1e-15)


def test_double_integrator_with_drag_matches_the_closed_form():
    c, dt = 0.5, 0.1
    r, v, u = np.array([[[1.0, 2.0]]]), np.array([[[3.0, -1.0]]]), np.array([[[0.5, 2.0]]])
    decay = math.exp(-c * dt)
    v_exact = v * decay + u * (1 - decay) / c
    r_exact = r + v * (1 - decay) / c + u * (dt / c - (1 - decay) / c**2)
    r1, v1 = DoubleIntegrator(drag=c).step(r, v, u, dt, {"drag": np.full(1, c)})
    assert np.allclose(r1, r_exact, rtol=0, atol=1e-13) and np.allclose(v1, v_exact, rtol=0, atol=1e-13)
    r2, v2 = DoubleIntegrator(drag=c, integrator="rk4").step(r, v, u, dt, {"drag": np.full(1, c)})
    assert np.allclose(r2, r_exact, rtol=0, atol=1e-7) and np.allclose(v2, v_exact, rtol=0, atol=1e-7)


# -- obstacles and leaders ----------------------------------------------------------

def test_circle_measure():
    distance, direction = CIRCLE.measure(np.array([[[13.0, 4.0], [10.0, 0.0], [10.0, -1.0]]]), 0.0, {})
    assert np.allclose(distance, [[5.0, 0.0, 1.0]])
    assert np.allclose(direction[0], [[0.6, 0.8], [0.0, 0.0], [0.0, -1.0]])   # no direction at the core


def test_circle_in_3d_is_a_vertical_cylinder():
    cylinder = Circle(center=[10.0, 0.0, 5.0], radius=2.0)
    distance, direction = cylinder.measure(np.array([[[13.0, 4.0, 100.0]]]), 0.0, {})
    assert np.allclose(distance, [[5.0]])
    assert np.allclose(direction, [[[0.6, 0.8, 0.0]]])


def test_circle_passed():
    # moving (1, 1): not passed before the centre's perpendicular, passed after
    before = CIRCLE.passed(np.array([[5.0, -5.0]]), np.array([[1.0, 1.0]]), 0.0, {})
    after = CIRCLE.passed(np.array([[15.0, 5.0]]), np.array([[1.0, 1.0]]), 0.0, {})
    assert before.tolist() == [False] and after.tolist() == [True]


def test_circle_validation():
    with pytest.raises(ValueError, match="center"):
        Circle(center=[1.0], radius=1.0)


def test_constant_velocity_leader():
    leader = ConstantVelocityLeader(start=[-50.0, -50.0], velocity=[5.0, 5.0])
    position, velocity = leader.state(10.0, 3)
    assert position.shape == velocity.shape == (3, 2)
    assert np.allclose(position, 0.0) and np.allclose(velocity, 5.0)
    with pytest.raises(ValueError, match="as many components"):
        ConstantVelocityLeader(start=[0.0, 0.0], velocity=[1.0, 1.0, 1.0])


@pytest.mark.parametrize("t, position, velocity", [
    (0.0, [0, 0], [1, 0]), (2.0, [2, 0], [1, 0]), (3.0, [3, 0], [0, 1]),
    (5.0, [3, 2], [0, 1]), (7.0, [3, 4], [0, 1]), (9.0, [3, 6], [0, 1]),
])
def test_waypoint_leader_continue(t, position, velocity):
    leader = WaypointLeader(waypoints=[[0, 0], [3, 0], [3, 4]], speed=1.0)
    r, v = leader.state(t, 2)
    assert np.allclose(r, [position, position]) and np.allclose(v, [velocity, velocity])


def test_waypoint_leader_stop_and_speed():
    leader = WaypointLeader(waypoints=[[0, 0], [3, 0], [3, 4]], speed=2.0, after_end="stop")
    r, v = leader.state(1.0, 1)
    assert np.allclose(r, [[2, 0]]) and np.allclose(v, [[2, 0]])
    r, v = leader.state(10.0, 1)
    assert np.allclose(r, [[3, 4]]) and np.allclose(v, [[0, 0]])


@pytest.mark.parametrize("waypoints, words", [
    ([[0, 0]], "at least two"), ([[0, 0], [1, 1, 1]], "same dimension"),
    ([[0, 0], [0, 0], [1, 1]], "differ"),
])
def test_waypoint_leader_validation(waypoints, words):
    with pytest.raises(ValueError, match=words):
        WaypointLeader(waypoints=waypoints, speed=1.0)


# -- schedules ------------------------------------------------------------------------

def distance_context(distances, passed=False):
    ctx = context(positions=np.zeros((len(distances), 2, 2)) + [[0, 0], [3, 4]],
                  velocities=np.zeros((len(distances), 2, 2)), passed=passed)
    ctx.leader_obstacle_distance = np.asarray(distances, dtype=float)
    return ctx


def test_constant_schedule():
    out = ConstantSchedule().select(distance_context([1.0, 2.0]), {}, {})
    assert out.tolist() == [0, 0] and out.dtype == np.int64


def test_latched_switch_latches():
    schedule = LatchedDistanceSwitch()
    state = schedule.init_state(2)
    params = {"switch_distance": np.array([50.0, 30.0])}
    assert schedule.select(distance_context([60.0, 60.0]), params, state).tolist() == [0, 0]
    assert schedule.select(distance_context([40.0, 40.0]), params, state).tolist() == [1, 0]
    assert schedule.select(distance_context([80.0, 20.0]), params, state).tolist() == [1, 1]


def test_hysteresis_switch_returns_to_cruise_once_passed_and_far():
    schedule = HysteresisDistanceSwitch(hysteresis=10.0)
    state = schedule.init_state(1)
    params = {"switch_distance": np.array([50.0])}
    modes = [schedule.select(distance_context([d], passed=p), params, state)[0]
             for d, p in [(60, False), (45, False), (55, False), (55, True), (61, True), (45, True)]]
    assert modes == [0, 1, 1, 1, 0, 1]


# -- checks ---------------------------------------------------------------------------

def test_agent_separation():
    ctx = context()                                    # 5 m apart
    assert AgentSeparation(min_distance=5.0).failed(ctx).tolist() == [False]
    assert AgentSeparation(min_distance=5.0001).failed(ctx).tolist() == [True]


def test_obstacle_clearance():
    ctx = context()                # agent 2 is sqrt(65) - 2 = 6.06 m from the surface (agent 1: 8 m)
    closest = math.sqrt(65.0) - 2.0
    assert ObstacleClearance(min_clearance=closest - 1e-9).failed(ctx).tolist() == [False]
    assert ObstacleClearance(min_clearance=closest + 1e-9).failed(ctx).tolist() == [True]
    assert ObstacleClearance(min_clearance=100.0).failed(context(obstacles=())).tolist() == [False]


def test_finite_state():
    bad = V.copy()
    bad[0, 1, 0] = np.nan
    assert FiniteState().failed(context()).tolist() == [False]
    assert FiniteState().failed(context(velocities=bad)).tolist() == [True]


# -- metrics --------------------------------------------------------------------------

def test_formation_velocity_error():
    # spread |v1 - v2| = sqrt(5); lag sqrt(|(0, -1)|^2 + |(-1, 1)|^2) = sqrt(3)
    assert np.allclose(formation_velocity_error(V, LEADER_V), [math.sqrt(5) + math.sqrt(3)])
    stacked = np.stack([V[0], V[0] * 0 + LEADER_V])
    assert np.allclose(formation_velocity_error(stacked, np.concatenate([LEADER_V, LEADER_V])),
                       [math.sqrt(5) + math.sqrt(3), 0.0])


def settle_context(t, error_small, mode, passed, dt=1.0):
    """One agent pair whose velocity error is 0.01 (small) or 1 (large) m/s."""
    offset = 0.005 if error_small else 0.5
    velocities = np.array([[[1.0 + offset, 1.0], [1.0 - offset, 1.0]]])
    return context(velocities=velocities, step=int(round(t / dt)), dt=dt, passed=passed, mode=mode)


def run_metric(metric, steps, dt=1.0):
    state = metric.init_state(1)
    for t, small, mode, passed in steps:
        metric.update(settle_context(t, small, mode, passed, dt), {}, state, dt)
    return state


def test_paper_settling_counts_unsettled_avoidance_steps():
    # (t, error small?, mode, leader passed?)
    steps = [(0, False, 0, False),     # cruise: not counted
             (1, False, 1, False),     # avoidance, unsettled: +dt
             (2, True, 1, False),      # settled but not yet passed: neither counted nor done
             (3, False, 1, True),      # +dt
             (4, False, 1, True),      # +dt
             (5, True, 1, True)]       # passed and settled: done
    metric = PaperSettling(tolerance=0.05)
    state = run_metric(metric, steps[:-1])
    assert not metric.done(state)[0] and np.isnan(metric.value(state)[0])
    assert metric.partial(state)[0] == 3.0
    metric.update(settle_context(*steps[-1]), {}, state, 1.0)
    assert metric.done(state).tolist() == [True]
    assert metric.value(state).tolist() == [3.0]
    # done is final: later steps change nothing
    metric.update(settle_context(6, False, 1, True), {}, state, 1.0)
    assert metric.value(state).tolist() == [3.0]


def test_paper_settling_in_cruise_only_is_zero():
    metric = PaperSettling()
    state = run_metric(metric, [(0, False, 0, False), (1, False, 0, True), (2, True, 0, True)])
    assert metric.value(state).tolist() == [0.0]


HOLD_STEPS = [(0, False, 0, False),   # cruise
              (1, False, 1, False),   # gains switch: the clock starts at 1
              (2, False, 1, True),    # leader passed at 2
              (3, True, 1, True),     # enters the band at 3 ...
              (4, False, 1, True),    # ... and leaves it
              (5, True, 1, True),     # enters again at 5
              (6, True, 1, True),
              (7, True, 1, True)]     # held for 2 s: settled, time = 5 - 1 = 4


def test_hold_band_settling_gain_switch_trigger():
    metric = HoldBandSettling(tolerance=0.05, hold=2.0)
    state = run_metric(metric, HOLD_STEPS[:-1])
    assert not metric.done(state)[0] and np.isnan(metric.value(state)[0])
    state = run_metric(metric, HOLD_STEPS)
    assert metric.done(state).tolist() == [True]
    assert metric.value(state).tolist() == [4.0]


def test_hold_band_settling_obstacle_passed_trigger():
    metric = HoldBandSettling(tolerance=0.05, hold=2.0, trigger="obstacle-passed")
    assert metric.value(run_metric(metric, HOLD_STEPS)).tolist() == [3.0]     # 5 - 2


def test_hold_band_settling_without_a_switch_starts_at_the_passage():
    steps = [(t, small, 0, passed) for t, small, _, passed in HOLD_STEPS]
    metric = HoldBandSettling(tolerance=0.05, hold=2.0)
    assert metric.value(run_metric(metric, steps)).tolist() == [3.0]


def test_hold_band_settling_needs_the_whole_hold():
    metric = HoldBandSettling(tolerance=0.05, hold=3.0)
    state = run_metric(metric, HOLD_STEPS)
    assert not metric.done(state)[0]


def test_hold_band_zero_hold_settles_on_entry():
    metric = HoldBandSettling(tolerance=0.05, hold=0.0)
    assert metric.value(run_metric(metric, HOLD_STEPS[:4])).tolist() == [2.0]    # 3 - 1


def test_hold_band_hold_of_n_steps_despite_rounding():
    # dt = 0.1 and hold = 0.3: three steps after entry, with t = k * 0.1 rounding
    metric = HoldBandSettling(tolerance=0.05, hold=0.3)
    steps = [(0.0, False, 1, True), (0.1, True, 1, True), (0.2, True, 1, True),
             (0.3, True, 1, True), (0.4, True, 1, True)]
    state = run_metric(metric, steps[:4], dt=0.1)
    assert not metric.done(state)[0]
    state = run_metric(metric, steps, dt=0.1)
    assert metric.done(state)[0] and np.isclose(metric.value(state)[0], 0.1)


def test_simple_metrics():
    first = context(acceleration=np.array([[[3.0, 4.0], [0.0, 1.0]]]),
                    saturated=np.array([[True, False]]))
    moved = R.copy()
    moved[0, 1] = [1.0, 1.0]                   # the pair is sqrt(2) apart at the second step
    fast = V * 3.0                              # agent 2 reaches 6 m/s
    second = context(positions=moved, velocities=fast, acceleration=np.zeros((1, 2, 2)),
                     saturated=np.array([[True, True]]))
    expected = {MinAgentDistance: math.sqrt(2), MinObstacleClearance: math.sqrt(65.0) - 2.0,
                SaturatedSteps: 3.0, PeakSpeed: 6.0, ControlEffort: (25.0 + 1.0) * 0.1}
    for cls, value in expected.items():
        metric = cls()
        state = metric.init_state(1)
        for ctx in (first, second):
            metric.update(ctx, {}, state, 0.1)
        assert np.allclose(metric.value(state), [value]), cls.__name__
        assert not metric.done(state)[0]


def test_min_obstacle_clearance_without_obstacles_is_inf():
    metric = MinObstacleClearance()
    state = metric.init_state(1)
    metric.update(context(obstacles=()), {}, state, 0.1)
    assert metric.value(state).tolist() == [math.inf]
