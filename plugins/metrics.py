"""Metrics: settling times and figures of merit, each streaming over observed steps."""

from __future__ import annotations

from typing import ClassVar

import numpy as np

from formation.interfaces import Metric, SettlingMetric
from formation.kernels import MetricKernels, NoKernel, Packed, SettlingKernels
from formation.params import Param

_K = "formation.plugins.metrics_kernels:"


def formation_velocity_error(velocities: np.ndarray, leader_velocity: np.ndarray) -> np.ndarray:
    """The paper's error ``sqrt(sum_{i<j} |v_i - v_j|^2) + sqrt(sum_i |v_i - v_vl|^2)``.

    Parameters
    ----------
    velocities : ndarray, shape (..., A, D)
    leader_velocity : ndarray, shape (..., D)

    Returns
    -------
    ndarray, shape (...,)
    """
    agents = velocities.shape[-2]
    upper_i, upper_j = np.triu_indices(agents, k=1)
    # Fancy indexing returns a non-C-ordered array, and a reduction over a
    # non-contiguous block sums in an order that depends on the batch size;
    # contiguous copies make every candidate's sum the same alone or batched.
    pair = np.ascontiguousarray(velocities[..., upper_i, :] - velocities[..., upper_j, :])
    spread = np.sqrt(np.sum(pair**2, axis=(-2, -1)))
    return spread + leader_velocity_error(velocities, leader_velocity)


def leader_velocity_error(velocities: np.ndarray, leader_velocity: np.ndarray) -> np.ndarray:
    """The lag part of :func:`formation_velocity_error` alone, ``sqrt(sum_i |v_i - v_vl|^2)``:
    O(A) where the pairs are O(A^2), for large swarms. Shapes as there."""
    lag = np.ascontiguousarray(velocities - leader_velocity[..., None, :])
    return np.sqrt(np.sum(lag**2, axis=(-2, -1)))


def _error_scratch(layout) -> int:
    """The velocity error's squares: every pair's, then every agent's lag."""
    return (layout.agents * (layout.agents - 1) // 2 + layout.agents) * layout.dim


class PaperSettling(SettlingMetric):
    """The paper's settling time, exactly as its published numbers were computed.

    At every observed step: ``E`` is :func:`formation_velocity_error`. If the
    leader has passed every obstacle and ``E < tolerance`` the run has settled
    and stops. Otherwise, if a gain mode other than the first (cruise) is
    active and ``E >= tolerance``, the settling time grows by ``dt``. So it
    counts unsettled steps from the gain switch until the first settled step
    after the leader passes the obstacle; positions never enter.

    Parameters
    ----------
    tolerance : float, m/s
        Settled when ``E`` is below this (published: 0.05 m/s).
    """

    result_name = "settling_time"
    params = (Param("tolerance", "m/s", "settled when the velocity error is below this", 0.05,
                    lower=0.0, lower_open=True),)

    kernels = SettlingKernels(
        start=_K + "settling_start_paper", value=_K + "settling_value", done=_K + "settling_done",
        partial=_K + "paper_partial", update=_K + "paper_update",
        reads=("state", "dt", "mode", "leader_passed", "velocities", "leader_velocity", "scratch",
               "sum_workspace"))

    def kernel_pack(self, layout):
        """(tolerance); ``scratch`` holds the velocity error's squares."""
        return Packed([self.tolerance], state=6, scratch=_error_scratch(layout))

    def error(self, positions, velocities, leader_position, leader_velocity):
        return formation_velocity_error(velocities, leader_velocity)

    def init_state(self, batch):
        return {"value": np.zeros(batch), "done": np.zeros(batch, dtype=bool)}

    def update(self, ctx, params, state, dt):
        error = formation_velocity_error(ctx.velocities, ctx.leader_velocity)
        settled = error < self.tolerance
        state["done"] |= ctx.leader_passed & settled
        counting = ~state["done"] & (ctx.mode > 0) & ~settled
        state["value"][counting] += dt

    def value(self, state):
        return np.where(state["done"], state["value"], np.nan)

    def partial(self, state):
        return state["value"].copy()

    def done(self, state):
        return state["done"]


class HoldBandSettling(SettlingMetric):
    """Standard settling time: the error enters a band and stays there for a hold time.

    The clock starts at ``trigger``: the first step with a non-cruise gain
    mode (``gain-switch``) or the leader's passage of the last obstacle
    (``obstacle-passed``); if the gains never switch, at the passage. The run
    has settled once ``E < tolerance`` has held for ``hold`` seconds in a row
    after the passage; the settling time is the start of that stretch minus
    the clock's start.

    Parameters
    ----------
    tolerance : float, m/s
        Band on the velocity error ``E``.
    hold : float, s
        How long ``E`` must stay inside the band.
    trigger : {"gain-switch", "obstacle-passed"}
        What starts the clock.
    velocity_error : {"formation", "leader"}
        ``E``: the paper's :func:`formation_velocity_error` (every pair's velocity
        difference and every agent's lag behind the leader, O(A^2) a step), or the lag
        alone, :func:`leader_velocity_error` (O(A), for large swarms).
    """

    result_name = "settling_time"
    params = (
        Param("tolerance", "m/s", "band on the velocity error", 0.05, lower=0.0, lower_open=True),
        Param("hold", "s", "time the error must stay in the band", 5.0, lower=0.0),
        Param("trigger", "-", "what starts the clock", "gain-switch", kind="str",
              choices=("gain-switch", "obstacle-passed")),
        Param("velocity_error", "-", "the error the band is on: every pair and the leader's "
              "lag, or the lag only", "formation", kind="str", choices=("formation", "leader")),
    )
    #: configurations formation.testing checks
    conformance_params: ClassVar = [{}, {"hold": 1.0, "trigger": "obstacle-passed"},
                                    {"hold": 0.0, "tolerance": 0.5},
                                    {"velocity_error": "leader", "tolerance": 0.5}]

    kernels = SettlingKernels(
        start=_K + "settling_start_hold", value=_K + "settling_value", done=_K + "settling_done",
        partial=_K + "hold_partial", update=_K + "hold_update",
        reads=("state", "t", "mode", "leader_passed", "velocities", "leader_velocity", "scratch",
               "sum_workspace"))

    def kernel_pack(self, layout):
        """(tolerance, hold - 1e-9, the clock starts at the gain switch, the error is the
        leader's lag only)."""
        if self.trigger not in ("gain-switch", "obstacle-passed"):
            raise NoKernel(f"trigger={self.trigger!r}")
        leader = self.velocity_error == "leader"
        return Packed([self.tolerance, self.hold - 1e-9, float(self.trigger == "gain-switch"),
                       float(leader)], state=6,
                      scratch=layout.agents * layout.dim if leader else _error_scratch(layout))

    def error(self, positions, velocities, leader_position, leader_velocity):
        if self.velocity_error == "leader":
            return leader_velocity_error(velocities, leader_velocity)
        return formation_velocity_error(velocities, leader_velocity)

    def init_state(self, batch):
        nan = np.full(batch, np.nan)
        return {"switch": nan.copy(), "passage": nan.copy(), "entered": nan.copy(),
                "value": nan.copy(), "elapsed": np.zeros(batch), "done": np.zeros(batch, dtype=bool)}

    def update(self, ctx, params, state, dt):
        t = ctx.t
        newly_switched = np.isnan(state["switch"]) & (ctx.mode > 0)
        state["switch"][newly_switched] = t
        newly_passed = np.isnan(state["passage"]) & ctx.leader_passed
        state["passage"][newly_passed] = t
        error = self.error(ctx.positions, ctx.velocities, ctx.leader_position, ctx.leader_velocity)
        inside = ctx.leader_passed & (error < self.tolerance)
        entering = inside & np.isnan(state["entered"])
        state["entered"][entering] = t
        state["entered"][~inside] = np.nan
        # a small slack so that hold = n * dt is reached after n steps despite rounding
        held = inside & ~state["done"] & (t - state["entered"] >= self.hold - 1e-9)
        if self.trigger == "gain-switch":
            start = np.where(np.isnan(state["switch"]), state["passage"], state["switch"])
        else:
            start = state["passage"]
        state["value"][held] = (state["entered"] - start)[held]
        state["done"] |= held
        # counted so far: from the clock's start to now, or to the band entry while inside,
        # so it never decreases and equals the settling time when the hold completes
        running = ~state["done"] & ~np.isnan(start)
        counted = np.where(inside, state["entered"], t) - start
        state["elapsed"][running] = counted[running]

    def partial(self, state):
        return np.where(state["done"], state["value"], state["elapsed"])

    def done(self, state):
        return state["done"]


class MinAgentDistance(Metric):
    """Smallest distance between two agents' centres over the run, in m."""

    result_name = "min_agent_distance"
    unit = "m"
    sense = "max"

    kernels = MetricKernels(update=_K + "min_agent_update", value=_K + "value", start=_K + "start_inf",
                            reads=("state", "closest_pair_distance"))

    def kernel_pack(self, layout):
        return Packed(state=1)

    def init_state(self, batch):
        return {"value": np.full(batch, np.inf)}

    def update(self, ctx, params, state, dt):
        np.minimum(state["value"], np.min(ctx.distances, axis=(1, 2)), out=state["value"])


class AvoidanceAgentDistance(Metric):
    """Smallest distance between two agents' centres once the leader nears an obstacle, in m.

    The window opens at the first observed step where the leader is closer
    than ``opens_within`` to the nearest obstacle's core (a circle's centre:
    the distance the gain schedules compare with their switch distance) and
    stays open to the end of the run. The leader's path is a function of
    time alone, so no design variable moves the window, whereas the run-long
    ``min_agent_distance`` of the paper's scenario is reached in the initial
    square within the first 0.2 s and never sees the manoeuvre. The value is
    ``inf`` if the window never opens.

    Parameters
    ----------
    opens_within : float, m
        Leader-obstacle core distance below which the window opens. Static,
        so that no design vector can move it.
    """

    result_name = "avoidance_agent_distance"
    unit = "m"
    sense = "max"
    params = (Param("opens_within", "m", "leader-obstacle core distance that opens the window",
                    30.0, lower=0.0),)
    #: configurations formation.testing checks (the synthetic leader comes within 12-18 m)
    conformance_params: ClassVar = [{}, {"opens_within": 15.0}]

    kernels = MetricKernels(update=_K + "avoidance_agent_update", value=_K + "value", start=_K + "start_inf",
                            reads=("state", "leader_obstacle_distance", "closest_pair_distance"))

    def kernel_pack(self, layout):
        return Packed([self.opens_within], state=2)

    def init_state(self, batch):
        return {"value": np.full(batch, np.inf), "open": np.zeros(batch, dtype=bool)}

    def update(self, ctx, params, state, dt):
        state["open"] |= ctx.leader_obstacle_distance < self.opens_within
        closest = np.min(ctx.distances, axis=(1, 2))
        np.minimum(state["value"], closest, out=state["value"], where=state["open"])


class MinObstacleClearance(Metric):
    """Smallest distance from an agent's centre to an obstacle surface over the run, in m."""

    result_name = "min_obstacle_distance"
    unit = "m"
    sense = "max"

    kernels = MetricKernels(update=_K + "min_obstacle_update", value=_K + "value", start=_K + "start_inf",
                            reads=("state", "min_clearance", "obstacle_radius"))

    def kernel_pack(self, layout):
        return Packed(state=1)

    def init_state(self, batch):
        return {"value": np.full(batch, np.inf)}

    def update(self, ctx, params, state, dt):
        if ctx.clearance.shape[1]:
            np.minimum(state["value"], np.min(ctx.clearance, axis=(1, 2)), out=state["value"])


class SaturatedSteps(Metric):
    """Number of agent-steps whose acceleration command was clipped."""

    result_name = "saturated_steps"
    unit = "agent-steps"

    kernels = MetricKernels(update=_K + "saturated_update", value=_K + "value",
                            reads=("state", "saturated"))

    def kernel_pack(self, layout):
        return Packed(state=1)

    def init_state(self, batch):
        return {"value": np.zeros(batch)}

    def update(self, ctx, params, state, dt):
        state["value"] += np.sum(ctx.saturated, axis=1)


class PeakSpeed(Metric):
    """Largest agent speed over the run, in m/s."""

    result_name = "peak_speed"
    unit = "m/s"

    kernels = MetricKernels(update=_K + "peak_speed_update", value=_K + "value",
                            reads=("state", "velocities"))

    def kernel_pack(self, layout):
        return Packed(state=1)

    def init_state(self, batch):
        return {"value": np.zeros(batch)}

    def update(self, ctx, params, state, dt):
        speed = np.sqrt(np.max(np.sum(ctx.velocities**2, axis=-1), axis=1))
        np.maximum(state["value"], speed, out=state["value"])


class ControlEffort(Metric):
    """Integrated squared acceleration ``sum_k sum_i |u_i|^2 dt`` over the run, in m^2/s^3."""

    result_name = "control_effort"
    unit = "m^2/s^3"

    kernels = MetricKernels(update=_K + "effort_update", value=_K + "value",
                            reads=("state", "dt", "acceleration", "scratch", "sum_workspace"))

    def kernel_pack(self, layout):
        return Packed(state=1, scratch=layout.agents * layout.dim)

    def init_state(self, batch):
        return {"value": np.zeros(batch)}

    def update(self, ctx, params, state, dt):
        state["value"] += np.sum(ctx.acceleration**2, axis=(1, 2)) * dt


class FinalLeaderDistance(Metric):
    """Largest agent-leader distance at the last observed step, in m.

    The paper's settling error uses velocities only, so a design can "settle"
    with the swarm far from its leader (a weak ring spring and a strong
    obstacle push scatter it); a ceiling on this metric keeps such designs
    out of a study.
    """

    result_name = "final_leader_distance"
    unit = "m"

    kernels = MetricKernels(update=_K + "final_leader_update", value=_K + "value",
                            reads=("state", "positions", "leader_position"))

    def kernel_pack(self, layout):
        return Packed(state=1)

    def init_state(self, batch):
        return {"value": np.zeros(batch)}

    def update(self, ctx, params, state, dt):
        state["value"][:] = np.max(ctx.leader_distance, axis=1)
