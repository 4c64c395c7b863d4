"""What the engine takes and gives: the closed loop, the candidates' parameters, the results.

:class:`Model` (a fully built closed loop, its step order one of
:data:`ORDERS`) and :class:`CandidateParams` (every candidate's tunables and
gains) go in; :class:`Outcome` (per-candidate results) and, for a recorded
run, one :class:`Trace` per candidate come out. Both backends share them: the
numpy loop of :mod:`formation.engine.numpy_engine`, which re-exports every name of this
module, and the compiled path, :mod:`formation.engine.fast`.
:func:`check_trace_size` bounds the memory a recorded run may take.

This module knows numpy arrays and the abstract interfaces, nothing else.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from formation.errors import ScenarioError
from formation.interfaces import (ControllerTerm, Dynamics, FailureCheck, GainSchedule, Leader, Limits,
                         Metric, Obstacle, SafetyFilter, SettlingMetric)

ORDERS = ("paper", "standard")


@dataclass
class Model:
    """A fully built closed loop, ready to simulate.

    Attributes
    ----------
    terms : dict of str to ControllerTerm
        Summed in this order.
    initial_positions, initial_velocities : ndarray, shape (A, D) or (B, A, D)
    dt : float
        Step in s.
    steps : int
        Maximum number of observed steps (horizon / dt).
    order : str
        One of :data:`ORDERS`.
    """

    dynamics: Dynamics
    terms: dict[str, ControllerTerm]
    schedule: GainSchedule
    leader: Leader
    obstacles: list[Obstacle]
    limits: Limits
    checks: list[FailureCheck]
    settling: SettlingMetric
    metrics: list[Metric]
    initial_positions: np.ndarray
    initial_velocities: np.ndarray
    dt: float
    steps: int
    order: str = "standard"
    settling_cap: float | None = None
    """Stop a candidate once its settling metric's partial value reaches this (s)."""
    filter: SafetyFilter | None = None
    """Applied to the terms' sum before the limits (``controller.filter``); ``None``: no filter."""

    @property
    def all_metrics(self) -> list[Metric]:
        return [self.settling, *self.metrics]


@dataclass
class CandidateParams:
    """Per-candidate values of every tunable parameter and gain.

    Attributes
    ----------
    components : dict of str to dict of str to ndarray (B,)
        Tunable parameters by component key (``"dynamics"``, ``"terms.<id>"``,
        ``"filter"``, ``"schedule"``, ``"obstacles[<i>]"``, ``"metrics.<result_name>"``).
        A tunable missing here takes the component's attribute (the scenario's value).
    gains : dict of str to dict of str to ndarray (B, n_modes)
        Gains by term id and gain name, one column per schedule mode.
    """

    components: dict[str, dict[str, np.ndarray]] = field(default_factory=dict)
    gains: dict[str, dict[str, np.ndarray]] = field(default_factory=dict)

    @property
    def batch(self) -> int:
        for table in (*self.components.values(), *self.gains.values()):
            for values in table.values():
                return len(values)
        raise ValueError("CandidateParams holds no arrays; give at least one gain")

    def subset(self, keep: np.ndarray) -> "CandidateParams":
        return CandidateParams(
            {key: {n: a[keep] for n, a in table.items()} for key, table in self.components.items()},
            {key: {n: a[keep] for n, a in table.items()} for key, table in self.gains.items()},
        )

    def for_component(self, key: str) -> dict[str, np.ndarray]:
        return self.components.get(key, {})


@dataclass
class Trace:
    """One candidate's recorded run, one row per observed step.

    Attributes
    ----------
    time : ndarray, shape (T,)
    positions, velocities, acceleration : ndarray, shape (T, A, D)
    leader_position, leader_velocity : ndarray, shape (T, D)
    mode : ndarray of int, shape (T,)
    error : ndarray, shape (T,)
        The settling metric's error signal.
    params : CandidateParams or None
        This candidate's parameters (a batch of one): what a design set, e.g.
        an obstacle's radius, for figures of the run.
    filter_active, filter_change, filter_infeasibility : ndarray, shape (T, A), or None
        What the safety filter did to the command of each observed step (the
        step context's fields of those names); ``None`` without a filter.
    barrier : ndarray, shape (T,), or None
        The step's lowest barrier value (``nan`` where nothing was filtered).
    """

    time: np.ndarray
    positions: np.ndarray
    velocities: np.ndarray
    acceleration: np.ndarray
    leader_position: np.ndarray
    leader_velocity: np.ndarray
    mode: np.ndarray
    error: np.ndarray
    params: CandidateParams | None = None
    filter_active: np.ndarray | None = None
    filter_change: np.ndarray | None = None
    filter_infeasibility: np.ndarray | None = None
    barrier: np.ndarray | None = None


@dataclass
class Outcome:
    """Per-candidate results of one engine run, every array shape (B,).

    Attributes
    ----------
    metrics : dict of str to ndarray
        Each metric's value by its ``result_name``; the settling metric's is
        ``nan`` where the run failed or never settled.
    settled : ndarray of bool
    failure : list of (str or None)
        The first failure check that fired, by its ``reason``.
    steps : ndarray of int
        Observed steps before the run stopped.
    traces : list of Trace, or None
    """

    metrics: dict[str, np.ndarray]
    settled: np.ndarray
    failure: list
    steps: np.ndarray
    partial: np.ndarray
    traces: list | None = None


MAX_TRACE_BYTES = 2**30
"""Largest recorded trace of one run of the engine (steps x agents x batch), 1 GiB."""


def check_trace_size(model, batch: int) -> None:
    """Refuse a recorded run whose traces would exceed :data:`MAX_TRACE_BYTES`.

    Raises
    ------
    ScenarioError
        With the estimate and the limit.
    """
    agents, dim = model.initial_positions.shape[-2:]
    per_step = agents * dim * 3 + 2 * dim + 2  # positions, velocities, command; leader; time, mode
    if model.filter is not None:
        per_step += 3 * agents + 1             # what the filter did
    size = 8 * per_step * (model.steps + 1) * batch
    if size > MAX_TRACE_BYTES:
        raise ScenarioError(f"recording {batch} run(s) of {model.steps:,} steps x {agents} agents needs "
                            f"about {size / 2**30:.3g} GiB, above the limit of "
                            f"{MAX_TRACE_BYTES / 2**30:g} GiB; shorten time.horizon, raise time.dt or "
                            f"record fewer designs", path="time.horizon")
