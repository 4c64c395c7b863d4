"""Packing: a model and its candidate parameters as the kernels' arrays.

:func:`pack` returns the kernels' arguments in their order (the parameters of
:func:`formation.fast.drivers._run_serial` before the outputs); every one is a fresh, C-ordered
float64 or int64 array of fixed ndim, so each kernel has exactly one
compiled signature.
"""

from __future__ import annotations

import numpy as np

from ..engine import CandidateParams, Model
from .adapters import (CHECK_ADAPTERS, DYNAMICS_ADAPTERS, LEADER_ADAPTERS, LIMITS_ADAPTERS,
                       METRIC_ADAPTERS, OBSTACLE_ADAPTERS, SCHEDULE_ADAPTERS, SETTLING_ADAPTERS,
                       TERM_ADAPTERS)
from .codes import (F_CAP, F_DT, F_HOLD_SLACK, F_HYSTERESIS, F_LEADER_SPEED, F_MAX_ACC,
                    F_MAX_SPEED, F_TOLERANCE, I_DYN, I_HAS_ACC, I_HAS_CAP, I_HAS_SPEED, I_LEADER,
                    I_LEADER_STOP, I_ORDER, I_POW_LOOP, I_SCHED, I_SETTLE, I_STEPS,
                    I_TRIGGER_SWITCH, N_F, N_I, ORDER_PAPER, ORDER_STANDARD)
from .npmath import power_loop


def _f(values) -> np.ndarray:
    """A fresh, writable, C-ordered float64 copy (one kernel signature for every call)."""
    return np.array(values, dtype=np.float64, order="C")


def _i(values) -> np.ndarray:
    return np.array(values, dtype=np.int64, order="C")


def _initial(values, batch: int) -> np.ndarray:
    values = np.asarray(values, dtype=np.float64)
    if values.ndim == 2:
        values = np.repeat(values[None], batch, axis=0)
    return np.ascontiguousarray(values, dtype=np.float64)


def _candidate_values(params: CandidateParams, key: str, name: str, default, batch: int):
    table = params.for_component(key)
    if name in table:
        return np.asarray(table[name], dtype=np.float64)
    return np.full(batch, float(default))


def _states(model: Model, batch: int):
    """Initial positions and velocities, (B, A, D) each."""
    positions = _initial(model.initial_positions, batch)
    velocities = _initial(model.initial_velocities, batch)
    if positions.shape[0] != batch or velocities.shape[0] != batch:
        raise ValueError(f"initial state holds {positions.shape[0]} candidates, the parameters "
                         f"{batch}")
    return positions, velocities


def _terms(model: Model, params: CandidateParams, agents: int, dim: int):
    """Every term's kind (T,), statics (T, 2), per-agent vectors (T, A, D), gains (B, T, modes)
    and tunable (B, T)."""
    batch = params.batch
    n_terms = len(model.terms)
    n_modes = len(model.schedule.modes)
    term_kind = np.zeros(n_terms, dtype=np.int64)
    term_par = np.zeros((n_terms, 2))
    term_vec = np.zeros((n_terms, agents, dim))
    gains = np.zeros((batch, n_terms, n_modes))
    tune = np.zeros((batch, n_terms))
    for k, (term_id, term) in enumerate(model.terms.items()):
        code, static, tunable, vectors = TERM_ADAPTERS[type(term)](term)
        term_kind[k] = code
        term_par[k] = static
        if vectors is not None:
            if vectors.shape != (agents, dim):   # as LeaderOffsetSpring.acceleration
                raise ValueError(f"offsets: expected {agents} offsets of {dim} components "
                                 f"(agents.count x agents.dim), got {vectors.shape[0]} of "
                                 f"{vectors.shape[1]}")
            term_vec[k] = vectors
        table = params.gains.get(term_id, {})
        if "gain" not in table:
            raise KeyError(f"no gain of term {term_id!r} in the candidate parameters")
        gains[:, k, :] = np.asarray(table["gain"], dtype=np.float64).reshape(batch, -1)[:, :n_modes]
        if tunable is not None:
            tune[:, k] = _candidate_values(params, f"terms.{term_id}", tunable,
                                           getattr(term, tunable), batch)
    return term_kind, term_par, term_vec, gains, tune


def _schedule(model: Model, params: CandidateParams, fpar, ipar) -> np.ndarray:
    """Writes the schedule's codes; returns the switch distances (B,)."""
    code, hysteresis, tunable = SCHEDULE_ADAPTERS[type(model.schedule)](model.schedule)
    ipar[I_SCHED] = code
    fpar[F_HYSTERESIS] = hysteresis
    if tunable is None:
        return np.zeros(params.batch)
    return _candidate_values(params, "schedule", tunable, getattr(model.schedule, tunable),
                             params.batch)


def _leader(model: Model, fpar, ipar):
    """Writes the leader's codes; returns its points, units and arrival times."""
    code, points, units, arrive, speed, stop = LEADER_ADAPTERS[type(model.leader)](model.leader)
    ipar[I_LEADER] = code
    ipar[I_LEADER_STOP] = stop
    fpar[F_LEADER_SPEED] = speed
    return points, units, arrive


def _obstacles(model: Model):
    """Centres (O, 2) and radii (O,)."""
    described = [OBSTACLE_ADAPTERS[type(o)](o) for o in model.obstacles]
    centers = np.array([c for c, _ in described], dtype=np.float64).reshape(len(described), 2)
    radii = np.array([r for _, r in described], dtype=np.float64)
    return centers, radii


def _observers(model: Model, fpar, ipar):
    """Writes the limits', settling metric's and cap's codes; returns the checks' and the
    metrics' kinds and numbers."""
    has_acc, max_acc, has_speed, max_speed = LIMITS_ADAPTERS[type(model.limits)](model.limits)
    ipar[I_HAS_ACC], ipar[I_HAS_SPEED] = int(has_acc), int(has_speed)
    fpar[F_MAX_ACC], fpar[F_MAX_SPEED] = max_acc, max_speed

    described = [CHECK_ADAPTERS[type(c)](c) for c in model.checks]
    check_kind = np.array([k for k, _ in described], dtype=np.int64)
    check_par = np.array([p for _, p in described], dtype=np.float64)

    settling = SETTLING_ADAPTERS[type(model.settling)]
    code, tolerance, hold_slack, trigger_switch = settling(model.settling)
    ipar[I_SETTLE], ipar[I_TRIGGER_SWITCH] = code, trigger_switch
    fpar[F_TOLERANCE], fpar[F_HOLD_SLACK] = tolerance, hold_slack
    described = [METRIC_ADAPTERS[type(m)](m) for m in model.metrics]
    metric_kind = np.array([k for k, _ in described], dtype=np.int64)
    metric_par = np.array([p for _, p in described], dtype=np.float64)
    cap = getattr(model, "settling_cap", None)
    ipar[I_HAS_CAP] = int(cap is not None)
    fpar[F_CAP] = 0.0 if cap is None else float(cap)
    return check_kind, check_par, metric_kind, metric_par


def pack(model: Model, params: CandidateParams) -> tuple:
    """The kernels' arguments for ``model`` and ``params`` (outputs excluded)."""
    dt = float(model.dt)
    fpar = np.zeros(N_F)
    ipar = np.zeros(N_I, dtype=np.int64)
    fpar[F_DT] = dt
    ipar[I_STEPS] = int(model.steps)
    ipar[I_ORDER] = ORDER_PAPER if model.order == "paper" else ORDER_STANDARD
    kind, coefficients = DYNAMICS_ADAPTERS[type(model.dynamics)](model.dynamics, dt)
    ipar[I_DYN] = kind
    for slot, value in coefficients.items():
        fpar[slot] = value

    positions, velocities = _states(model, params.batch)
    agents, dim = positions.shape[1:]
    term_kind, term_par, term_vec, gains, tune = _terms(model, params, agents, dim)
    switch = _schedule(model, params, fpar, ipar)
    points, units, arrive = _leader(model, fpar, ipar)
    centers, radii = _obstacles(model)
    check_kind, check_par, metric_kind, metric_par = _observers(model, fpar, ipar)
    ipar[I_POW_LOOP] = power_loop()
    return (_f(positions), _f(velocities), _f(gains), _f(tune), _f(switch), _i(term_kind),
            _f(term_par), _f(term_vec), _f(points), _f(units), _f(arrive), _f(centers), _f(radii),
            _i(check_kind), _f(check_par), _i(metric_kind), _f(metric_par), _f(fpar), _i(ipar))
