"""Adapters: each built-in class packed into the numbers its kernel reads.

One adapter per built-in class, in a table per interface keyed on the exact
class (a subclass or a third party's plug-in has none, so the model runs on
the numpy path). An adapter raises :class:`_NoKernel` for an option the
kernels do not implement. :func:`problems` lists what stops a model from
running on the fast path; :mod:`formation.fast.packing` calls the adapters to
fill the kernels' arrays.
"""

from __future__ import annotations

import math

import numpy as np

from ..engine import ORDERS, Model
from ..plugins import checks as _checks
from ..plugins import dynamics as _dynamics
from ..plugins import formation_terms as _formation_terms
from ..plugins import leaders as _leaders
from ..plugins import limits as _limits
from ..plugins import metrics as _metrics
from ..plugins import obstacles as _obstacles
from ..plugins import schedules as _schedules
from ..plugins import terms as _terms
from .codes import (CHECK_CLEARANCE, CHECK_FINITE, CHECK_SEPARATION, DYN_RK4, DYN_ZOH,
                    DYN_ZOH_DRAG, F_DECAY, F_DRAG, F_DT2_HALF, F_HALF_DT, F_PHI1, F_PHI2,
                    F_SIXTH_DT, LEADER_CONSTANT, LEADER_WAYPOINTS, METRIC_EFFORT,
                    METRIC_AVOIDANCE_AGENT, METRIC_FINAL_LEADER, METRIC_MIN_AGENT,
                    METRIC_MIN_OBSTACLE, METRIC_PEAK_SPEED, METRIC_SATURATED,
                    SCHED_CONSTANT, SCHED_HYSTERESIS, SCHED_LATCHED, SETTLE_HOLD, SETTLE_PAPER,
                    TERM_INVERSE_DISTANCE, TERM_OBSTACLE, TERM_OFFSET_SPRING, TERM_RING_SPRING,
                    TERM_UNIT_VECTOR, TERM_VELOCITY_CONSENSUS, TERM_VELOCITY_MATCH)


class _NoKernel(Exception):
    """A built-in component with an option the kernels do not implement."""


def _term_inverse(term):
    return TERM_INVERSE_DISTANCE, (0.0, 0.0), None, None


def _term_unit(term):
    return TERM_UNIT_VECTOR, (0.0, 0.0), None, None


def _term_consensus(term):
    return TERM_VELOCITY_CONSENSUS, (0.0, 0.0), None, None


def _term_ring(term):
    return TERM_RING_SPRING, (float(term.ring_radius), 0.0), None, None


def _term_match(term):
    return TERM_VELOCITY_MATCH, (0.0, 0.0), None, None


def _term_obstacle(term):
    if term.measure not in ("center", "surface"):
        raise _NoKernel(f"measure={term.measure!r}")
    return (TERM_OBSTACLE, (float(term.power), 1.0 if term.measure == "surface" else 0.0), "reach",
            None)


def _term_offset_spring(term):
    if term.frame not in ("world", "heading"):
        raise _NoKernel(f"frame={term.frame!r}")
    return (TERM_OFFSET_SPRING, (1.0 if term.frame == "heading" else 0.0, 0.0), None,
            np.asarray(term._offsets, dtype=np.float64))


#: term class -> (kind, (two static floats), name of its per-candidate tunable or None,
#: per-agent vectors (A, D) or None)
TERM_ADAPTERS = {
    _terms.InverseDistanceRepulsion: _term_inverse,
    _terms.UnitVectorRepulsion: _term_unit,
    _terms.VelocityConsensus: _term_consensus,
    _terms.LeaderRingSpring: _term_ring,
    _terms.LeaderVelocityMatch: _term_match,
    _terms.ObstaclePowerRepulsion: _term_obstacle,
    _formation_terms.LeaderOffsetSpring: _term_offset_spring,
}


def _dyn_double_integrator(dyn, dt):
    drag = float(dyn.drag)
    f = {F_DRAG: drag, F_HALF_DT: 0.5 * dt, F_SIXTH_DT: dt / 6.0, F_DT2_HALF: dt * dt / 2.0}
    if dyn.integrator == "rk4":
        return DYN_RK4, f
    if dyn.integrator != "zoh":
        raise _NoKernel(f"integrator={dyn.integrator!r}")
    if drag == 0.0:
        return DYN_ZOH, f
    decay = math.exp(-drag * dt)                 # as DoubleIntegrator.step
    phi1 = (1.0 - decay) / drag
    phi2 = (dt - phi1) / drag
    f.update({F_DECAY: decay, F_PHI1: phi1, F_PHI2: phi2})
    return DYN_ZOH_DRAG, f


DYNAMICS_ADAPTERS = {_dynamics.DoubleIntegrator: _dyn_double_integrator}


def _sched_constant(s):
    return SCHED_CONSTANT, 0.0, None


def _sched_latched(s):
    return SCHED_LATCHED, 0.0, "switch_distance"


def _sched_hysteresis(s):
    return SCHED_HYSTERESIS, float(s.hysteresis), "switch_distance"


#: schedule class -> (kind, hysteresis, name of its per-candidate tunable or None)
SCHEDULE_ADAPTERS = {
    _schedules.ConstantSchedule: _sched_constant,
    _schedules.LatchedDistanceSwitch: _sched_latched,
    _schedules.HysteresisDistanceSwitch: _sched_hysteresis,
}


def _leader_constant(leader):
    points = np.array([leader.start, leader.velocity], dtype=np.float64)
    dim = points.shape[1]
    return LEADER_CONSTANT, points, np.zeros((1, dim)), np.zeros(2), 0.0, 0


def _leader_waypoints(leader):
    if leader.after_end not in ("continue", "stop"):
        raise _NoKernel(f"after_end={leader.after_end!r}")
    return (LEADER_WAYPOINTS, np.asarray(leader._points, dtype=np.float64),
            np.asarray(leader._units, dtype=np.float64),
            np.asarray(leader._arrive, dtype=np.float64),
            float(leader.speed), int(leader.after_end == "stop"))


#: leader class -> (kind, points, units, arrival times, speed, stop-at-end)
LEADER_ADAPTERS = {
    _leaders.ConstantVelocityLeader: _leader_constant,
    _leaders.WaypointLeader: _leader_waypoints,
}


def _obstacle_circle(obstacle):
    return np.asarray(obstacle._center, dtype=np.float64)[:2], float(obstacle.radius)


OBSTACLE_ADAPTERS = {_obstacles.Circle: _obstacle_circle}


def _limits_norm_clip(limits):
    acc, speed = limits.max_acceleration, limits.max_speed
    return (acc is not None, 0.0 if acc is None else float(acc),
            speed is not None, 0.0 if speed is None else float(speed))


LIMITS_ADAPTERS = {_limits.NormClip: _limits_norm_clip}

CHECK_ADAPTERS = {
    _checks.AgentSeparation: lambda c: (CHECK_SEPARATION, float(c.min_distance)),
    _checks.ObstacleClearance: lambda c: (CHECK_CLEARANCE, float(c.min_clearance)),
    _checks.FiniteState: lambda c: (CHECK_FINITE, 0.0),
}


def _settle_paper(m):
    return SETTLE_PAPER, float(m.tolerance), 0.0, 0


def _settle_hold(m):
    if m.trigger not in ("gain-switch", "obstacle-passed"):
        raise _NoKernel(f"trigger={m.trigger!r}")
    return SETTLE_HOLD, float(m.tolerance), float(m.hold) - 1e-9, int(m.trigger == "gain-switch")


#: settling class -> (kind, tolerance, hold - 1e-9, trigger is gain-switch)
SETTLING_ADAPTERS = {_metrics.PaperSettling: _settle_paper, _metrics.HoldBandSettling: _settle_hold}

#: metric class -> (kind, its one static number or 0)
METRIC_ADAPTERS = {
    _metrics.MinAgentDistance: lambda m: (METRIC_MIN_AGENT, 0.0),
    _metrics.MinObstacleClearance: lambda m: (METRIC_MIN_OBSTACLE, 0.0),
    _metrics.SaturatedSteps: lambda m: (METRIC_SATURATED, 0.0),
    _metrics.PeakSpeed: lambda m: (METRIC_PEAK_SPEED, 0.0),
    _metrics.ControlEffort: lambda m: (METRIC_EFFORT, 0.0),
    _metrics.FinalLeaderDistance: lambda m: (METRIC_FINAL_LEADER, 0.0),
    _metrics.AvoidanceAgentDistance: lambda m: (METRIC_AVOIDANCE_AGENT, float(m.opens_within)),
}


def _components(model: Model):
    """(label, component, adapter table) for every component of ``model``."""
    yield "dynamics", model.dynamics, DYNAMICS_ADAPTERS
    for term_id, term in model.terms.items():
        yield f"terms.{term_id}", term, TERM_ADAPTERS
    yield "schedule", model.schedule, SCHEDULE_ADAPTERS
    yield "leader", model.leader, LEADER_ADAPTERS
    for i, obstacle in enumerate(model.obstacles):
        yield f"obstacles[{i}]", obstacle, OBSTACLE_ADAPTERS
    yield "limits", model.limits, LIMITS_ADAPTERS
    for i, check in enumerate(model.checks):
        yield f"checks[{i}]", check, CHECK_ADAPTERS
    yield "settling", model.settling, SETTLING_ADAPTERS
    for metric in model.metrics:
        yield f"metrics.{metric.result_name}", metric, METRIC_ADAPTERS


def problems(model: Model) -> list[str]:
    """One line per component of ``model`` without a kernel (numba's presence aside)."""
    found = []
    if model.order not in ORDERS:
        found.append(f"order {model.order!r}")
    for label, component, table in _components(model):
        adapter = table.get(type(component))
        if adapter is None:
            found.append(f"{label}: {type(component).__module__}.{type(component).__qualname__} "
                            f"has no fast-path kernel")
            continue
        try:
            if table is DYNAMICS_ADAPTERS:
                adapter(component, float(model.dt))
            else:
                adapter(component)
        except _NoKernel as exc:
            found.append(f"{label}: {type(component).__qualname__} option {exc} has no "
                            f"fast-path kernel")
    return found


