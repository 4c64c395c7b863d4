"""Fly a scenario's formation controller on RotorPy multirotors, beside the point-mass run.

The formation controller is the numpy engine's (:class:`formation.engine.stepper.ControllerStepper`):
at every formation step it reads the vehicles' measured positions and velocities, gives the
limited acceleration command of every agent, and judges the flown state with the
scenario's own checks and metrics; :class:`formation.flight.fleet.Fleet` flies the command
for one step. The flown run is therefore a :class:`formation.api.SimulationResult` with the
same metrics under the same names as :func:`formation.simulate` gives for the point mass.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from formation.api import SimulationResult, simulate
from formation.engine.stepper import ControllerStepper
from formation.flight.errors import require_rotorpy
from formation.flight.fleet import Fleet, FlightSettings


@dataclass
class FlightResult:
    """A design flown on multirotors and simulated on the point mass.

    Attributes
    ----------
    flown : SimulationResult
        The multirotor run, one row per design (``traces`` when recorded: the
        flown states at every observed formation step).
    point_mass : SimulationResult
        :func:`formation.simulate` of the same designs.
    settings : FlightSettings
    peak_altitude_error : ndarray, shape (B,)
        Largest deviation of any vehicle from the held altitude, m (``nan`` in 3-D).
    wall_time : float
        Seconds spent flying (the point mass not counted).
    """

    flown: SimulationResult
    point_mass: SimulationResult
    settings: FlightSettings
    peak_altitude_error: np.ndarray = field(default_factory=lambda: np.zeros(0))
    wall_time: float = 0.0

    def row(self, i: int = 0) -> dict:
        """Design ``i`` as JSON-ready values: the flown row's keys (those of
        ``formation simulate --json``), plus ``point_mass`` (the point-mass row) and
        ``flight`` (the settings, the peak altitude error, the wall time)."""
        flight = self.settings.as_dict()
        altitude = float(self.peak_altitude_error[i])
        flight.update(peak_altitude_error=None if np.isnan(altitude) else altitude,
                      wall_time=self.wall_time)
        return {**self.flown.row(i), "point_mass": self.point_mass.row(i), "flight": flight}


def fly(scenario, design=None, settings: FlightSettings | None = None,
        record: bool = False) -> FlightResult:
    """Fly ``design`` on ``scenario`` with one RotorPy multirotor per agent.

    Parameters
    ----------
    scenario : Scenario
    design : array_like, shape (n_design,) or (B, n_design), optional
        Raw design vectors (default: the scenario's initial point). Designs fly one
        after another (each vehicle is a Python object).
    settings : FlightSettings, optional
        Default: a Hummingbird, still air, aerodynamics on, RotorPy's attitude gains,
        100 Hz, 10 m altitude.
    record : bool
        Keep the flown trajectories (``flown.traces``; ``point_mass.traces`` too).

    Returns
    -------
    FlightResult

    Raises
    ------
    FlightError
        RotorPy missing (the message names the ``flight`` extra), or a setting RotorPy
        cannot fly (an inner rate that does not divide ``dt``, a Dryden wind without torch).
    DesignError
        As :func:`formation.simulate`.
    """
    import time

    from formation.flight.wind import WindSpec

    require_rotorpy()
    settings = settings or FlightSettings("hummingbird", WindSpec("none"))
    batch = scenario.design.as_batch(design)
    point_mass = simulate(scenario, batch, record=record, one_off=True)
    start = time.perf_counter()
    outcome, altitude = _fly_batch(scenario, batch, settings, record)
    wall = time.perf_counter() - start
    feasible = np.array([f is None for f in outcome.failure])
    units = {m.result_name: m.unit for m in scenario.model.all_metrics}
    flown = SimulationResult(batch, outcome.metrics, feasible, outcome.failure, outcome.settled,
                             outcome.steps, outcome.steps * scenario.model.dt, outcome.partial,
                             outcome.traces, units)
    if scenario.model.initial_positions.shape[-1] != 2:
        altitude = np.full(len(batch), np.nan)
    return FlightResult(flown, point_mass, settings, altitude, wall)


def _fly_batch(scenario, batch: np.ndarray, settings: FlightSettings, record: bool):
    """The engine's controller against the fleet until every candidate is done.

    Returns
    -------
    Outcome
    ndarray, shape (B,)
        Peak altitude error per candidate, m.
    """
    model = scenario.model
    stepper = ControllerStepper(model, scenario.candidate_params(batch), record)
    positions, velocities = stepper.initial_state
    fleet = Fleet(settings, positions, velocities, model.dt)
    step = 0
    while True:
        acceleration = stepper.command(step, positions, velocities)
        if stepper.done:
            break
        fleet.keep(stepper.kept)
        positions, velocities = fleet.fly(step * model.dt, acceleration)
        step += 1
    return stepper.outcome(), fleet.peak_altitude_error
