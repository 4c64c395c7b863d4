"""The batched simulation engine.

Simulates a batch of candidates (one per design vector) in one vectorised pass
over arrays shaped ``(B, A, D)``. Each candidate stops on its own the moment
its outcome is known (a failure check fires, or the settling metric says it
has settled); finished candidates are removed from the arrays (active-set
compaction) so they stop costing work. Every operation is elementwise or
reduces over agents only, so a candidate's numbers do not depend on which
other candidates share its batch: batch results equal one-by-one results
exactly.

What a run takes and gives (:class:`Model`, :class:`CandidateParams`,
:class:`Outcome`, :class:`Trace`, :data:`ORDERS`, :func:`check_trace_size`)
is defined in :mod:`formation.engine.data` and importable from here.

This module knows numpy arrays and the abstract interfaces, nothing else: no
YAML, no click, no optimiser.

Step orders
-----------
``paper``
    The order in which the paper's numbers were computed. The command at step
    0 is zero. At step ``k``: propagate with ``u_k``; choose the mode from the
    state at ``k+1`` and compute ``u_{k+1}``; then run failure checks and
    metrics on the state at ``k``, with the mode just chosen.
``standard``
    At step ``k``: choose the mode and compute ``u_k`` from the state at
    ``k``; run checks and metrics on that state; propagate.
"""

from __future__ import annotations

import numpy as np

# the engine's data, importable from formation.engine.numpy_engine (formation.engine.numpy_engine.Model, Outcome, ...)
from formation.engine.data import (MAX_TRACE_BYTES, ORDERS, CandidateParams, Model,  # noqa: F401
                          Outcome, Trace, check_trace_size)
from formation.errors import FormationError, PluginFailure
from formation.interfaces import StatefulDynamics, StatefulTerm, StepContext


def _broadcast_initial(values: np.ndarray, batch: int) -> np.ndarray:
    values = np.asarray(values, dtype=np.float64)
    if values.ndim == 2:
        return np.repeat(values[None], batch, axis=0)
    return values.copy()


class _Run:
    """Mutable state of one batched run; an implementation detail of :func:`run`."""

    def __init__(self, model: Model, params: CandidateParams, record: bool, blame: "_Blame"):
        self.model = model
        self.params = params
        self.blame = blame
        batch = params.batch
        self.alive = np.arange(batch)
        self.positions = _broadcast_initial(model.initial_positions, batch)
        self.velocities = _broadcast_initial(model.initial_velocities, batch)
        self.acceleration = np.zeros_like(self.positions)
        self.saturated = np.zeros(self.positions.shape[:2], dtype=bool)
        self.internal = None
        if isinstance(model.dynamics, StatefulDynamics):
            blame("dynamics", "dynamics", model.dynamics)
            _, agents, dim = self.positions.shape
            self.internal = np.zeros((batch, agents, int(model.dynamics.internal_size(dim))))
        blame("controller.schedule", "schedules", model.schedule)
        self.schedule_state = model.schedule.init_state(batch)
        if model.filter is not None:
            blame("controller.filter", "filters", model.filter)
            self.filter_state = model.filter.init_state(batch)
        self.metric_states = []
        for place, metric in _metric_places(model):
            blame(place, "metrics", metric)
            self.metric_states.append(metric.init_state(batch))
        self.term_states = {}
        for term_id, term in model.terms.items():
            if isinstance(term, StatefulTerm):
                blame(f"controller.terms.{term_id}", "terms", term)
                self.term_states[term_id] = term.init_state(batch)
        self.passed = np.zeros((batch, len(model.obstacles)), dtype=bool)
        self.radii = np.zeros((batch, len(model.obstacles)))
        for i, obstacle in enumerate(model.obstacles):
            blame(f"obstacles[{i}]", "obstacles", obstacle)
            radius = obstacle.radius_of(self.own_params(f"obstacles[{i}]", obstacle), batch)
            self.radii[:, i] = np.asarray(radius, dtype=np.float64).reshape(batch)
        self.final_metrics = {m.result_name: np.full(batch, np.nan) for m in model.all_metrics}
        self.settled = np.zeros(batch, dtype=bool)
        self.partial = np.full(batch, np.nan)
        self.failure: list = [None] * batch
        self.steps = np.zeros(batch, dtype=np.int64)
        self.record = [] if record else None

    def own_params(self, key: str, component) -> dict[str, np.ndarray]:
        """A component's tunables per candidate (``key`` in :class:`CandidateParams`), (B,) each."""
        return component.tunable_values(self.params.for_component(key), len(self.alive))

    # -- one step's pieces -------------------------------------------------
    def context(self, step: int, positions: np.ndarray, velocities: np.ndarray) -> StepContext:
        model, batch = self.model, positions.shape[0]
        t = step * model.dt
        self.blame("leader", "leaders", model.leader)
        leader_r, leader_v = model.leader.state(t, 1)
        leader_r = np.broadcast_to(leader_r, (batch, leader_r.shape[-1]))
        leader_v = np.broadcast_to(leader_v, (batch, leader_v.shape[-1]))
        dims = positions.shape
        if model.obstacles:
            distance, direction, leader_distance = self.measure_obstacles(
                t, positions, leader_r, leader_v)
        else:
            distance = np.zeros((batch, 0, dims[1]))
            direction = np.zeros((batch, 0, dims[1], dims[2]))
            leader_distance = np.full(batch, np.inf)
        return StepContext(step, t, positions, velocities, leader_r, leader_v, distance, direction,
                           self.radii, leader_distance, self.passed.all(axis=1))

    def measure_obstacles(self, t, positions, leader_r, leader_v):
        """Every obstacle at ``t``: agents' distances (B, O, A) and directions (B, O, A, D), the
        leader's distance to the nearest core (B,); advances the passage latches (B, O)."""
        measured, leader_distances = [], []
        leader_points = np.ascontiguousarray(leader_r)[:, None, :]
        for i, obstacle in enumerate(self.model.obstacles):
            self.blame(f"obstacles[{i}]", "obstacles", obstacle)
            params = self.own_params(f"obstacles[{i}]", obstacle)
            measured.append(obstacle.measure(positions, t, params))
            leader_distances.append(obstacle.measure(leader_points, t, params)[0][:, 0])
            waiting = ~self.passed[:, i]
            if waiting.any():
                now = obstacle.passed(np.ascontiguousarray(leader_r), np.ascontiguousarray(leader_v),
                                      t, params)
                self.passed[:, i] |= np.asarray(now, dtype=bool) & waiting
        distance = np.stack([m[0] for m in measured], axis=1)
        direction = np.stack([m[1] for m in measured], axis=1)
        return distance, direction, np.min(np.stack(leader_distances), axis=0)

    def control(self, ctx: StepContext) -> None:
        """Choose the mode and the limited command for ``ctx``; stores both on it."""
        model = self.model
        self.blame("controller.schedule", "schedules", model.schedule)
        mode = model.schedule.select(ctx, self.params.for_component("schedule"), self.schedule_state)
        ctx.mode = mode          # terms may read the mode just chosen (see StepContext.mode)
        rows = np.arange(ctx.batch)
        total = None
        for term_id, term in model.terms.items():
            term_params = dict(self.params.for_component(f"terms.{term_id}"))
            for gain, table in self.params.gains.get(term_id, {}).items():
                term_params[gain] = table[rows, mode]
            self.blame(f"controller.terms.{term_id}", "terms", term)
            if term_id in self.term_states:
                contribution = term.acceleration(ctx, term_params, self.term_states[term_id],
                                                 model.dt)
            else:
                contribution = term.acceleration(ctx, term_params)
            _check_shape(contribution, ctx.positions.shape, "acceleration")
            total = contribution if total is None else total + contribution
        if total is None:
            total = np.zeros_like(ctx.positions)
        if model.filter is not None:
            total = self.safety_filter(ctx, total)
        self.blame("limits", "limits", model.limits)
        ctx.acceleration, ctx.saturated = model.limits.limit(total, ctx.velocities)

    def safety_filter(self, ctx: StepContext, nominal: np.ndarray) -> np.ndarray:
        """The filtered command; records what the filter did on ``ctx`` (``filter_*``, ``barrier``)."""
        self.blame("controller.filter", "filters", self.model.filter)
        filtered, infeasibility, barrier = self.model.filter.filter(
            ctx, nominal, self.params.for_component("filter"), self.filter_state, self.model.dt)
        _check_shape(filtered, nominal.shape, "acceleration")
        ctx.filter_active = np.any(filtered != nominal, axis=-1)
        change = np.zeros(ctx.filter_active.shape)
        if ctx.filter_active.any():  # what the agents get, with the filter and without
            self.blame("limits", "limits", self.model.limits)
            with_filter, _ = self.model.limits.limit(filtered, ctx.velocities)
            without, _ = self.model.limits.limit(nominal, ctx.velocities)
            change = np.sqrt(np.sum((with_filter - without) ** 2, axis=-1))
        ctx.filter_change = change
        ctx.filter_infeasibility = np.asarray(infeasibility, dtype=np.float64).reshape(change.shape)
        ctx.barrier = np.asarray(barrier, dtype=np.float64).reshape(change.shape[:1])
        return filtered

    def propagate(self, positions, velocities, acceleration):
        model = self.model
        self.blame("dynamics", "dynamics", model.dynamics)
        params = self.own_params("dynamics", model.dynamics)
        if self.internal is None:
            positions, velocities = model.dynamics.step(positions, velocities, acceleration,
                                                        model.dt, params)
        else:
            positions, velocities, internal = model.dynamics.step(
                positions, velocities, acceleration, model.dt, params, self.internal)
            _check_shape(internal, self.internal.shape, "internal")
            self.internal = internal
        _check_shape(positions, acceleration.shape, "positions")
        _check_shape(velocities, acceleration.shape, "velocities")
        self.blame("limits", "limits", model.limits)
        return positions, model.limits.limit_speed(velocities)

    def observe(self, ctx: StepContext) -> np.ndarray:
        """Checks and metrics on an observed step; returns the finished mask (B,)."""
        model = self.model
        reason = np.full(ctx.batch, -1)
        for i, check in enumerate(model.checks):
            self.blame(f"checks[{i}]", "checks", check)
            hit = check.failed(ctx) & (reason < 0)
            reason[hit] = i
        for (place, metric), state in zip(_metric_places(model), self.metric_states):
            self.blame(place, "metrics", metric)
            metric.update(ctx, self.params.for_component(f"metrics.{metric.result_name}"),
                          state, model.dt)
        failed = reason >= 0
        self.blame("settling", "metrics", model.settling)
        settled = model.settling.done(self.metric_states[0]) & ~failed
        finished = failed | settled
        if model.settling_cap is not None:
            finished |= model.settling.partial(self.metric_states[0]) >= model.settling_cap
        if self.record is not None:
            self.record.append((self.alive.copy(), ctx))
        if finished.any():
            self.finish(finished, failed, settled, reason, ctx.step + 1)
        return finished

    def finish(self, finished, failed, settled, reason, steps) -> None:
        index = self.alive[finished]
        self.steps[index] = steps
        self.settled[index] = settled[finished]
        for i, local in zip(index, np.flatnonzero(finished)):
            if failed[local]:
                self.failure[i] = self.model.checks[reason[local]].reason
        self.store_metrics(finished)
        # a failed run has no settling time, whatever its metric says
        self.final_metrics[self.model.settling.result_name][index[failed[finished]]] = np.nan

    def store_metrics(self, mask: np.ndarray) -> None:
        index = self.alive[mask]
        for (place, metric), state in zip(_metric_places(self.model), self.metric_states):
            self.blame(place, "metrics", metric)
            self.final_metrics[metric.result_name][index] = metric.value(state)[mask]
        self.blame("settling", "metrics", self.model.settling)
        self.partial[index] = self.model.settling.partial(self.metric_states[0])[mask]

    def finish_at_horizon(self) -> None:
        """Candidates still running at the horizon: unsettled, metrics as they stand."""
        if len(self.alive):
            self.steps[self.alive] = self.model.steps
            self.store_metrics(np.ones(len(self.alive), dtype=bool))
            self.final_metrics[self.model.settling.result_name][self.alive] = np.nan

    def compact(self, keep: np.ndarray) -> None:
        self.alive = self.alive[keep]
        self.positions = self.positions[keep]
        self.velocities = self.velocities[keep]
        self.acceleration = self.acceleration[keep]
        self.saturated = self.saturated[keep]
        if self.internal is not None:
            self.internal = self.internal[keep]
        self.params = self.params.subset(keep)
        self.schedule_state = {k: v[keep] for k, v in self.schedule_state.items()}
        self.term_states = {term_id: {k: v[keep] for k, v in state.items()}
                            for term_id, state in self.term_states.items()}
        self.passed = self.passed[keep]
        self.radii = self.radii[keep]
        self.metric_states = [{k: v[keep] for k, v in s.items()} for s in self.metric_states]
        if self.model.filter is not None:
            self.filter_state = {k: v[keep] for k, v in self.filter_state.items()}


def run(model: Model, params: CandidateParams, record: bool = False) -> Outcome:
    """Simulate every candidate of ``params`` on ``model`` with the batched numpy loop.

    The compiled kernels are another backend (:mod:`formation.engine.backends`),
    chosen by the API layer, not here.

    Parameters
    ----------
    model : Model
    params : CandidateParams
        Per-candidate tunables and gains; the batch size is their length.
    record : bool
        Keep every observed step of every candidate (memory grows with
        ``steps * B * A * D``).

    Returns
    -------
    Outcome
    """
    if model.order not in ORDERS:
        raise ValueError(f"order must be one of {ORDERS}, got {model.order!r}")
    blame = _Blame()
    try:
        return _run_numpy(model, params, record, blame)
    except FormationError:
        raise
    except Exception as exc:
        failure = blame.failure(exc)
        if failure is None:
            raise
        raise failure from exc


def _run_numpy(model: Model, params: CandidateParams, record: bool, blame: "_Blame") -> Outcome:
    if record:
        check_trace_size(model, params.batch)
    state = _Run(model, params, record, blame)
    step_fn = _paper_step if model.order == "paper" else _standard_step
    ctx = state.context(0, state.positions, state.velocities)
    if model.order == "paper":
        ctx.acceleration = state.acceleration
        ctx.saturated = state.saturated
        if model.filter is not None:  # u_0 = 0 is not filtered: nothing done, no barrier computed
            ctx.filter_active = np.zeros(state.saturated.shape, dtype=bool)
            ctx.filter_change = np.zeros(state.saturated.shape)
            ctx.filter_infeasibility = np.zeros(state.saturated.shape)
            ctx.barrier = np.full(state.saturated.shape[0], np.nan)
    for step in range(model.steps):
        ctx, finished = step_fn(state, ctx, step)
        if finished.any():
            keep = ~finished
            state.compact(keep)
            ctx = ctx.subset(keep)
        if len(state.alive) == 0:
            break
    state.finish_at_horizon()
    blame("settling", "metrics", model.settling)
    traces = _assemble(model, state.record, params) if record else None
    return Outcome(state.final_metrics, state.settled, state.failure, state.steps, state.partial,
                   traces)


def _paper_step(state: _Run, ctx: StepContext, step: int):
    """Observe step ``k`` after computing ``u_{k+1}`` (``ctx`` holds state ``k`` and ``u_k``)."""
    positions, velocities = state.propagate(ctx.positions, ctx.velocities, ctx.acceleration)
    nxt = state.context(step + 1, positions, velocities)
    state.control(nxt)
    ctx.mode = nxt.mode
    finished = state.observe(ctx)
    return nxt, finished


def _standard_step(state: _Run, ctx: StepContext, step: int):
    state.control(ctx)
    finished = state.observe(ctx)
    positions, velocities = state.propagate(ctx.positions, ctx.velocities, ctx.acceleration)
    return state.context(step + 1, positions, velocities), finished


def _assemble(model: Model, record: list, params: CandidateParams) -> list[Trace]:
    rows: list[list] = [[] for _ in range(params.batch)]
    for alive, ctx in record:
        for local, index in enumerate(alive):
            rows[index].append((ctx, local))
    traces = []
    for index, items in enumerate(rows):
        def pick(attr, items=items):
            return np.array([getattr(c, attr)[i] for c, i in items])
        positions, velocities = pick("positions"), pick("velocities")
        leader_r, leader_v = pick("leader_position"), pick("leader_velocity")
        filtered = {}
        if model.filter is not None:   # what the filter did to each step's command
            filtered = {name: pick(name) for name in ("filter_active", "filter_change",
                                                      "filter_infeasibility", "barrier")}
            filtered["filter_active"] = filtered["filter_active"].astype(bool)
        traces.append(Trace(
            time=np.array([c.t for c, _ in items]), positions=positions, velocities=velocities,
            acceleration=pick("acceleration"), leader_position=leader_r, leader_velocity=leader_v,
            mode=pick("mode").astype(int),
            error=model.settling.error(positions, velocities, leader_r, leader_v),
            params=params.subset(np.array([index])), **filtered))
    return traces


def _metric_places(model: Model):
    """``(YAML place, metric)`` of every metric, the settling metric first."""
    return [("settling", model.settling), *((f"metrics[{i}]", m) for i, m in enumerate(model.metrics))]


def _check_shape(array, expected: tuple, what: str) -> None:
    shape = getattr(array, "shape", None)
    if shape != expected:
        raise ValueError(f"returned {what} of shape {shape}, expected {expected} (B, A, D)")


class _Blame:
    """The plug-in the numpy path is calling, so that its exception can name it.

    Set before every call of a component (an attribute write: cheap on the
    hot path); :meth:`failure` turns an exception raised inside the call
    into a :class:`PluginFailure` naming the YAML place, the plug-in and its
    distribution (named by the registry through :func:`formation.errors.name_distribution`:
    the engine does not import the registry, a higher layer).
    """

    def __init__(self):
        self.place, self.group, self.component = "", "", None

    def __call__(self, place: str, group: str, component) -> None:
        self.place, self.group, self.component = place, group, component

    def failure(self, exc: Exception) -> PluginFailure | None:
        if self.component is None:
            return None
        name = getattr(self.component, "name", "") or type(self.component).__name__
        what = f"{type(exc).__name__}: {exc}".splitlines()[0]
        return PluginFailure(self.place, name, None, what, group=self.group)
