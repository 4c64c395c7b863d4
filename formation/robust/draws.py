"""A scenario's draws, built once and simulated as batches of candidates x draws.

Each draw is the scenario with the draw's ``--set`` values written in. Draws
that differ only in the agents' initial state (the paper's velocity noise)
share one model: their rows go to the engine as one job of
``candidates x draws`` rows, each row with its own initial state. A draw
that changes anything else (an obstacle's radius, the leader's velocity)
gets a model of its own, and a job of ``candidates`` rows.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field

import numpy as np

from formation.errors import ScenarioError
from formation.execution.executors import InProcess, Job
from formation.scenario.uncertainty import apply_draw

INITIAL_STATE = "agents.initial"
"""Draw paths under this prefix change the initial state only."""


@dataclass
class _Family:
    """Draws that share a model: the scenario, its plain tree and the draws' indices."""

    scenario: object
    tree: dict
    draws: list = field(default_factory=list)


@dataclass
class DrawOutcome:
    """Results of candidates x draws, every array shape (C, K).

    Attributes
    ----------
    metrics : dict of str to ndarray
    settled : ndarray of bool
    failure : ndarray of object
        The failure reason of each run, or ``None``.
    partial : ndarray
        Settling time counted when the run stopped.
    steps : ndarray of int
    """

    metrics: dict
    settled: np.ndarray
    failure: np.ndarray
    partial: np.ndarray
    steps: np.ndarray


class DrawSet:
    """The draws of one study, ready to simulate.

    Parameters
    ----------
    scenario : Scenario
        The nominal scenario (its ``model.settling_cap`` applies to every draw).
    draws : list of dict
        ``{path: value}`` per draw (:meth:`Uncertainty.sample`).

    Raises
    ------
    ScenarioError
        A draw makes the scenario invalid (named by its index and values).
    """

    def __init__(self, scenario, draws: list[dict]):
        from formation.scenario.loading import build

        self.scenario = scenario
        self.values = [dict(d) for d in draws]
        self.cap = scenario.model.settling_cap
        self.families: list[_Family] = []
        by_key: dict[str, int] = {}       # structural values -> family index
        self.family_of = np.zeros(len(draws), dtype=np.int64)
        positions, velocities = [], []
        for k, draw in enumerate(self.values):
            try:
                built = build(apply_draw(scenario.tree, draw), scenario.source)
            except ScenarioError as exc:
                raise ScenarioError(f"draw {k} makes the scenario invalid: {exc}",
                                    path="uncertainty") from None
            structural = {p: v for p, v in draw.items() if not p.startswith(INITIAL_STATE)}
            key = json.dumps(structural, sort_keys=True)
            if key not in by_key:  # its rows bring their own initial states
                by_key[key] = len(self.families)
                self.families.append(_Family(built, apply_draw(scenario.tree, structural)))
            self.families[by_key[key]].draws.append(k)
            self.family_of[k] = by_key[key]
            positions.append(built.model.initial_positions)
            velocities.append(built.model.initial_velocities)
        self.positions = positions
        self.velocities = velocities
        self.metric_names = [m.result_name for m in scenario.model.all_metrics]

    def __len__(self) -> int:
        return len(self.values)

    def run(self, design: np.ndarray, draws=None, executor=None, cap: float | None = None
            ) -> DrawOutcome:
        """Simulate every candidate of ``design`` (C, n) on the draws ``draws`` (K',).

        Parameters
        ----------
        design : ndarray, shape (C, n)
        draws : sequence of int, optional
            Draw indices (default: all), in the column order of the result.
        executor : Executor, optional
            Default: in process.
        cap : float, optional
            Stop a run once its settling time reaches this (s), besides the
            scenario's own cap.
        """
        design = np.atleast_2d(np.asarray(design, dtype=np.float64))
        draws = np.arange(len(self)) if draws is None else np.asarray(draws, dtype=np.int64)
        cap = tighter_cap(self.cap, cap)
        jobs, places = [], []
        for f, family in enumerate(self.families):
            columns = np.flatnonzero(self.family_of[draws] == f)
            if len(columns) == 0:
                continue
            members = draws[columns]
            positions = np.concatenate([self._stack(self.positions, members)] * len(design))
            velocities = np.concatenate([self._stack(self.velocities, members)] * len(design))
            jobs.append(Job(family.tree, self.scenario.source,
                            np.repeat(design, len(columns), axis=0), positions, velocities, cap,
                            family.scenario))
            places.append(columns)
        outcomes = (executor or InProcess()).run(jobs)
        return self._scatter(len(design), len(draws), outcomes, places)

    @staticmethod
    def _stack(states, members) -> np.ndarray:
        return np.stack([np.asarray(states[k], dtype=np.float64) for k in members])

    def _scatter(self, candidates, width, outcomes, places) -> DrawOutcome:
        shape = (candidates, width)
        metrics = {name: np.full(shape, np.nan) for name in self.metric_names}
        settled = np.zeros(shape, dtype=bool)
        failure = np.full(shape, None, dtype=object)
        partial = np.full(shape, np.nan)
        steps = np.zeros(shape, dtype=np.int64)
        for outcome, columns in zip(outcomes, places):
            block = (candidates, len(columns))
            for name in self.metric_names:
                metrics[name][:, columns] = outcome.metrics[name].reshape(block)
            settled[:, columns] = outcome.settled.reshape(block)
            failure[:, columns] = np.array(outcome.failure, dtype=object).reshape(block)
            partial[:, columns] = outcome.partial.reshape(block)
            steps[:, columns] = outcome.steps.reshape(block)
        return DrawOutcome(metrics, settled, failure, partial, steps)


def tighter_cap(first: float | None, second: float | None) -> float | None:
    """The smaller of two settling caps, either of which may be ``None`` (no cap)."""
    known = [c for c in (first, second) if c is not None]
    return min(known) if known else None
