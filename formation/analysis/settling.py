"""The linear model's prediction of the return to formation after the obstacle.

1. Simulate the design (recorded, numpy engine) and find the moment the
   obstacle's influence has faded: the leader has passed every obstacle and,
   from then on, every agent's obstacle contribution (the summed command with
   the obstacles minus the summed command without them, so any plug-in term
   counts) stays below 5 % of the acceleration limit.
2. Take the simulated state at that moment, relative to the leader, and its
   deviation from the nearest copy (turned about the leader, relabelled) of
   the equilibrium of the mode active then.
3. Run the linear closed loop (``control.initial_response``) from that
   deviation (for stateful dynamics with the internal state's deviation from
   its rest too: the engine's internal state at that moment, replayed from the
   recorded commands) and evaluate the scenario's settling error (the paper's
   :func:`~formation.plugins.metrics.formation_velocity_error`) on its
   states: the predicted remaining settling time is the time after which it
   stays below the scenario's tolerance.
4. Compare with the nonlinear simulation from the same moment: from a run
   continued past its stop, the time after which its error stays below the
   tolerance (the same criterion), and the time the scenario's settling
   metric stopped the run (a hold-band metric stops a hold time later).

The nonlinear run saturates each agent's command at the acceleration limit;
the linear model has no limit. Where the simulated return is saturated the
linear model returns faster than the agents can; the fraction of
agent-steps saturated after the fade and the linear model's peak command
say how much.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field

import numpy as np

from formation.analysis.closedloop import ClosedLoop
from formation.analysis.operating import AnalysisError, operating_point
from formation.analysis.plant import replay_internal

FADE_FRACTION = 0.05
"""The obstacle's influence has faded below this fraction of the acceleration limit (of the
obstacles' peak push in the run when the scenario has no acceleration limit)."""


@dataclass
class SettlingPrediction:
    """Predicted against simulated remaining settling time from the fade moment.

    Times are seconds after ``fade_time`` unless named otherwise; ``None``
    where not available (``reason`` says why).
    """

    fade_time: float | None = None
    fade_threshold: float | None = None
    mode: str | None = None
    predicted: float | None = None
    """Linear model: the error stays below the tolerance from this time on."""
    predicted_first: float | None = None
    """Linear model: the error first drops below the tolerance."""
    simulated: float | None = None
    """Nonlinear run (continued past its stop): the error stays below the tolerance from this
    time on (the linear prediction's criterion)."""
    simulated_stop: float | None = None
    """Nonlinear run: when the scenario's settling metric stopped it (a hold-band metric
    stops a hold time after the error entered the band; the paper's at the first step below)."""
    settling_time: float | None = None
    """The scenario's settling time of the run (its metric)."""
    tolerance: float | None = None
    initial_error: float | None = None
    deviation: float | None = None
    """Largest agent position deviation from the equilibrium at the fade moment, m."""
    equilibrium_radius: float | None = None
    saturated_fraction: float | None = None
    """Share of agent-steps from the fade until the simulated settling with the command at the
    acceleration limit."""
    linear_peak_acceleration: float | None = None
    """Largest agent command of the linear model after the fade, m/s^2."""
    acceleration_limit: float | None = None
    unsaturated: float | None = None
    """The nonlinear closed loop in continuous time *without* the acceleration limit, from the
    same state: when its error stays below the tolerance. Between the linear prediction and the
    simulation, it separates the limit's share of the difference from the rest of the
    nonlinearity (and from the held command)."""
    ratio: float | None = None
    """predicted / simulated."""
    reason: str = ""
    curves: dict = field(default_factory=dict, repr=False)
    """time, linear error, nonlinear error after the fade (for plots)."""

    def as_dict(self) -> dict:
        out = dataclasses.asdict(self)
        out.pop("curves")
        return out


def acceleration_limit(model) -> float | None:
    value = getattr(model.limits, "max_acceleration", None)
    return float(value) if isinstance(value, (int, float)) and np.isfinite(value) else None


def tolerance_of(model) -> float:
    value = getattr(model.settling, "tolerance", None)
    if not isinstance(value, (int, float)):
        raise AnalysisError(f"the settling metric {model.settling.display_name()} has no "
                            f"tolerance to settle to")
    return float(value)


def _continued_model(model, steps: int):
    """The model with a settling metric that never stops the run, for ``steps`` steps."""
    original = model.settling
    cls = type(original)
    continued_cls = type(f"Continued{cls.__name__}", (cls,), {
        "done": lambda self, state: np.zeros(len(state["value"]), dtype=bool)})
    continued = continued_cls(**original.get_params())
    return dataclasses.replace(model, settling=continued, steps=steps, settling_cap=None)


def obstacle_influence(loop: ClosedLoop, trace) -> np.ndarray:
    """Per-step, per-agent norm of the obstacles' share of the command, (T, A), m/s^2."""
    model = loop.model
    steps = len(trace.time)
    if not model.obstacles:
        return np.zeros((steps, loop.agents))
    rho = trace.positions - trace.leader_position[:, None, :]
    w = trace.velocities - trace.leader_velocity[:, None, :]
    design = np.repeat(loop.design[:1], steps, axis=0)
    per_step = ClosedLoop(loop.scenario, design, loop.point)
    out = []
    for obstacles in (model.obstacles, []):
        ctx = per_step.context(rho, w, obstacles=obstacles, leader_position=trace.leader_position,
                               leader_velocity=trace.leader_velocity, mode=trace.mode,
                               times=trace.time)
        out.append(sum(per_step.term_accelerations(ctx, per_step.params).values()))
    return np.linalg.norm(out[0] - out[1], axis=-1)


def passed_mask(model, trace, params=None) -> np.ndarray:
    """The leader has passed every obstacle, latched per obstacle, (T,).

    ``params``: the traced design's :class:`~formation.engine.numpy_engine.CandidateParams`
    (one row), for obstacles with tunables; the scenario's values without it.
    """
    steps = len(trace.time)
    if not model.obstacles:
        return np.ones(steps, dtype=bool)
    marks = []
    for i, o in enumerate(model.obstacles):
        table = {} if params is None else params.for_component(f"obstacles[{i}]")
        own = o.tunable_values({k: np.repeat(np.asarray(v)[:1], steps) for k, v in table.items()},
                               steps)
        now = o.passed_trace(trace.leader_position, trace.leader_velocity, trace.time, own)
        marks.append(np.logical_or.accumulate(now))
    return np.all(marks, axis=0)


def _stays_below(times: np.ndarray, error: np.ndarray, tol: float) -> tuple[float | None, float | None]:
    """First time below ``tol`` and the time from which it stays below (None if never)."""
    below = error < tol
    first = float(times[np.argmax(below)]) if below.any() else None
    if not below[-1]:
        return first, None
    above = np.flatnonzero(~below)
    stays = float(times[0]) if len(above) == 0 else float(times[above[-1] + 1])
    return first, stays


def predict_settling(scenario, design, equilibrium_of, linearise_fn,
                     extra: float = 30.0) -> SettlingPrediction:
    """Predicted and simulated remaining settling time of one design.

    Parameters
    ----------
    scenario : Scenario
    design : array_like (n,)
    equilibrium_of : callable(loop, target (A, D)) -> offsets (A, D)
        The equilibrium copy nearest the simulated formation.
    linearise_fn : callable(loop, offsets) -> Linearisation
    extra : float
        How long the nonlinear run is continued past its stop, s (at least; a quarter of
        the run if that is longer), to see that its error stays below the tolerance.
    """
    import control

    from formation.api import simulate
    from formation.engine.numpy_engine import run

    model = scenario.model
    out = SettlingPrediction(tolerance=tolerance_of(model), acceleration_limit=acceleration_limit(model))
    x = scenario.design.as_batch(design)
    quick = simulate(scenario, x)
    out.settling_time = None if np.isnan(quick.settling_time[0]) else float(quick.settling_time[0])
    stop_step = int(quick.steps[0])
    stopped_settled = bool(quick.settled[0])
    steps = min(model.steps, stop_step + int(np.ceil(max(extra, 0.25 * stop_step * model.dt)
                                                      / model.dt)))
    outcome = run(_continued_model(model, steps), scenario.candidate_params(x), record=True)
    trace = outcome.traces[0]
    dt = model.dt

    loop = ClosedLoop(scenario, x[0], operating_point(scenario))
    influence = obstacle_influence(loop, trace)
    limit = out.acceleration_limit
    threshold = FADE_FRACTION * (limit if limit is not None else max(float(influence.max()), 1e-12))
    out.fade_threshold = threshold
    passed = passed_mask(model, trace, scenario.candidate_params(x))
    strong = np.flatnonzero(np.any(influence >= threshold, axis=1) | ~passed)
    fade = 0 if len(strong) == 0 else int(strong[-1]) + 1
    if quick.failure[0] is not None and stop_step <= fade:
        out.reason = f"the run failed ({quick.failure[0]}) before the obstacle's influence faded"
        return out
    if fade >= len(trace.time):
        out.reason = "the obstacle's influence never faded within the simulated run"
        return out
    t_fade = round(float(trace.time[fade]), 9)
    out.fade_time = t_fade
    mode = int(trace.mode[fade])
    out.mode = scenario.modes[mode]

    # the nonlinear remaining time
    if stopped_settled:
        t_stop = (stop_step - 1) * dt
        out.simulated_stop = max(0.0, round(t_stop - t_fade, 9))
    after = slice(fade, None)
    times = trace.time[after] - t_fade
    nonlinear_error = trace.error[after]
    if quick.failure[0] is None and stopped_settled:
        _, stays = _stays_below(times, nonlinear_error, out.tolerance)
        out.simulated = None if stays is None else round(stays, 9)
    if limit is not None:
        end = times[-1] if out.simulated is None else out.simulated
        norms = np.linalg.norm(trace.acceleration[after][times <= end + 1e-9], axis=-1)
        out.saturated_fraction = float(np.mean(norms >= limit * (1 - 1e-9)))

    # the linear prediction from the simulated state at the fade moment
    point = operating_point(scenario, out.mode, t=t_fade)
    fade_loop = ClosedLoop(scenario, x[0], point)
    rho = trace.positions[fade] - trace.leader_position[fade]
    w = trace.velocities[fade] - trace.leader_velocity[fade]
    offsets = equilibrium_of(fade_loop, rho)
    lin = linearise_fn(fade_loop, offsets)
    out.deviation = float(np.max(np.linalg.norm(rho - offsets, axis=-1)))
    out.equilibrium_radius = float(np.max(np.linalg.norm(offsets, axis=-1)))
    if lin.verdict == "unstable":
        out.reason = "the linearised loop of the mode at the fade moment is unstable"
        return out
    internal = None
    if fade_loop.plant.stateful:     # the engine's internal state at the fade, replayed
        internal = replay_internal(model.dynamics, trace.positions, trace.velocities,
                                   trace.acceleration, dt,
                                   fade_loop.plant.params_for(1), fade)
    x0 = lin.state(rho - offsets, w, None if internal is None else internal - lin.internal_rest)
    settling = model.settling
    rate = max(lin.slowest_decay_rate, 1e-6) if np.isfinite(lin.slowest_decay_rate) else 1.0
    e0 = float(settling.error(trace.positions[fade], trace.velocities[fade],
                              trace.leader_position[fade], trace.leader_velocity[fade]))
    out.initial_error = e0
    horizon = max(20.0, 3.0 * np.log(max(e0, out.tolerance) / out.tolerance + 1.0) / rate + 10.0)
    horizon = min(horizon, model.steps * dt)
    system = lin.ss()
    while True:
        timepts = np.arange(int(np.ceil(horizon / dt)) + 1) * dt
        with np.errstate(all="ignore"):
            response = control.initial_response(system, timepts, x0, return_states=True)
        states = np.asarray(response.states).T                            # (T, 2n)
        d_rho, d_w = fade_loop.unpack(states)
        leader = [model.leader.state(t_fade + t, 1) for t in timepts]
        lr = np.array([lv[0][0] for lv in leader])
        lv = np.array([lv[1][0] for lv in leader])
        positions = lr[:, None, :] + offsets + d_rho
        velocities = lv[:, None, :] + d_w
        linear_error = settling.error(positions, velocities, lr, lv)
        first, stays = _stays_below(timepts, linear_error, out.tolerance)
        if stays is not None or horizon >= model.steps * dt:
            break
        horizon = min(2.0 * horizon, model.steps * dt)
    out.predicted = None if stays is None else round(stays, 9)
    out.predicted_first = None if first is None else round(first, 9)
    command = states @ lin.command.T                                            # (T, n)
    out.linear_peak_acceleration = float(np.max(np.linalg.norm(
        command.reshape(len(timepts), fade_loop.agents, fade_loop.dim), axis=-1)))
    span = 1.5 * max(out.predicted or 0.0, out.simulated or 0.0) + 20.0
    out.unsaturated = _unsaturated(fade_loop, rho, w, internal, timepts[timepts <= span],
                                   settling, model, t_fade, out.tolerance)
    if out.predicted is not None and out.simulated:
        out.ratio = out.predicted / out.simulated
    out.curves = {"time": timepts, "linear_error": linear_error, "nonlinear_time": times,
                  "nonlinear_error": nonlinear_error}
    if out.predicted is None:
        out.reason = "the linear model's error does not stay below the tolerance within the horizon"
    elif limit is None:
        out.reason = ("no acceleration limit: the obstacle counted as faded below 5% of its own "
                      "peak push")
    return out


def _unsaturated(loop: ClosedLoop, rho, w, internal, timepts, settling, model, t_fade,
                 tol) -> float | None:
    """When the unlimited nonlinear closed loop's error stays below ``tol`` (see ``unsaturated``),
    from ``rho``, ``w`` (A, D) and the dynamics' ``internal`` state (A, K; ``None``: none)."""
    from scipy.integrate import solve_ivp

    shape = (1, loop.agents, loop.dim)

    def rhs(t, x):
        r, v = (a.reshape(shape) for a in loop.unpack(x))
        acc = loop.acceleration(r[:, None], v[:, None])[:, 0]
        if internal is None:
            rates = loop.plant.derivative(r, v, acc)
        else:
            rates = loop.plant.full_derivative(r, v, loop.unpack_internal(x)[None], acc)
        return np.concatenate([part.ravel() for part in rates])

    with np.errstate(all="ignore"):
        sol = solve_ivp(rhs, (0.0, float(timepts[-1])), loop.pack(rho, w, internal),
                        t_eval=timepts, method="LSODA", rtol=1e-7, atol=1e-9)
    if not sol.success or sol.y.shape[1] != len(timepts):
        return None
    r, v = loop.unpack(sol.y.T)
    leader = [model.leader.state(t_fade + t, 1) for t in timepts]
    lr = np.array([item[0][0] for item in leader])
    lv = np.array([item[1][0] for item in leader])
    error = settling.error(lr[:, None, :] + r, lv[:, None, :] + v, lr, lv)
    _, stays = _stays_below(timepts, error, tol)
    return None if stays is None else round(stays, 9)
