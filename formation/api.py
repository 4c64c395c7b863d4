"""The Python API: ``load_scenario`` and ``simulate``."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from formation.engine.backends import NumpyBackend, choose
from formation.engine.numpy_engine import Outcome, Trace
from formation.errors import FormationTypeError
from formation.scenario.loading import Scenario, require_scenario


@dataclass
class SimulationResult:
    """Per-candidate results of :func:`simulate`, every array shape (B,).

    Attributes
    ----------
    design : ndarray, shape (B, n_design)
        The raw design vectors simulated.
    settling_time : ndarray
        Seconds; ``nan`` where the run failed or never settled.
    feasible : ndarray of bool
        No failure check fired.
    failure : list of (str or None)
        The reason of the first failure (``"agent collision"``, ``"obstacle hit"``,
        ``"non-finite state"``) or ``None``.
    settled : ndarray of bool
    min_agent_distance, min_obstacle_distance : ndarray
        Closest agent pair (m) and closest approach to an obstacle surface (m).
    metrics : dict of str to ndarray
        Every metric by name (the four above included).
    steps : ndarray of int
        Observed steps before the run stopped.
    partial : ndarray
        The settling time counted so far when the run stopped, defined for
        every candidate (the censored figure of a failed or unsettled run).
    duration : ndarray
        Simulated time before the run stopped, s.
    traces : list of Trace or None
        Trajectories, when requested.
    """

    design: np.ndarray
    metrics: dict[str, np.ndarray]
    feasible: np.ndarray
    failure: list
    settled: np.ndarray
    steps: np.ndarray
    duration: np.ndarray
    partial: np.ndarray
    traces: list[Trace] | None = None
    units: dict[str, str] = field(default_factory=dict)

    @property
    def settling_time(self) -> np.ndarray:
        return self.metrics["settling_time"]

    @property
    def min_agent_distance(self) -> np.ndarray:
        return self.metrics["min_agent_distance"]

    @property
    def min_obstacle_distance(self) -> np.ndarray:
        return self.metrics["min_obstacle_distance"]

    def __len__(self) -> int:
        return len(self.feasible)

    def row(self, i: int) -> dict[str, Any]:
        """Candidate ``i`` as plain Python values (JSON-ready; ``nan`` becomes ``None``)."""
        out: dict[str, Any] = {"design": [float(x) for x in self.design[i]]}
        for name, values in self.metrics.items():
            out[name] = _scalar(values[i])
        out.update(feasible=bool(self.feasible[i]), failure=self.failure[i],
                   settled=bool(self.settled[i]), steps=int(self.steps[i]),
                   duration=_scalar(self.duration[i]))
        return out


def _scalar(value) -> float | None:
    value = float(value)
    return None if np.isnan(value) else value


def simulate(scenario: Scenario, design=None, record: bool = False,
             executor=None, backend: str | None = None,
             one_off: bool = False) -> SimulationResult:
    """Simulate one or many design vectors on a scenario in one batched pass.

    Parameters
    ----------
    scenario : Scenario
        From :func:`load_scenario`.
    design : array_like, shape (n_design,) or (B, n_design), optional
        Raw design vectors; ``None`` simulates the scenario's initial point.
    record : bool
        Keep the trajectories (``result.traces``).
    executor : Executor, optional
        Where to run the batch (:mod:`formation.execution.executors`; default: this
        process). Results do not depend on it. Not with ``record``.
    backend : {"auto", "numpy", "compiled"}, optional
        What simulates the batch (:func:`formation.engine.backends.choose`; default:
        the compiled kernels when every component has one, unless
        ``FORMATION_ENGINE=numpy``). Recording always runs numpy.
    one_off : bool
        A simulation not followed by many more (a command's single run):
        with the default backend, a batch of at most
        :data:`formation.engine.backends.SMALL_BATCH` then runs on numpy while the
        compiled step loop is not built yet (seconds, against tens of seconds
        for a first compile; the same numbers), unless the scenario has more
        obstacles than :data:`formation.engine.backends.SMALL_LAYOUT_OBSTACLES`
        (numpy measures them one by one).

    Returns
    -------
    SimulationResult

    Raises
    ------
    DesignError
        Wrong number of values, or a value outside its parameter's domain.
    """
    scenario = require_scenario(scenario)
    if not isinstance(record, bool):
        raise FormationTypeError(f"record: expected True or False, got {record!r}")
    batch = scenario.design.as_batch(design)
    if executor is not None and not record:
        from formation.execution.executors import job_for

        outcome: Outcome = executor.run([job_for(scenario, batch, backend=backend)])[0]
    elif record:
        outcome = NumpyBackend().run(scenario.model, scenario.candidate_params(batch), record=True)
    else:
        outcome = choose(scenario.model, backend, batch=len(batch) if one_off else None).run(
            scenario.model, scenario.candidate_params(batch))
    feasible = np.array([f is None for f in outcome.failure])
    units = {m.result_name: m.unit for m in scenario.model.all_metrics}
    return SimulationResult(batch, outcome.metrics, feasible, outcome.failure, outcome.settled,
                            outcome.steps, outcome.steps * scenario.model.dt, outcome.partial,
                            outcome.traces, units)
