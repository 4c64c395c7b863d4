"""Fly one design on every draw of a scenario's uncertainty section.

A robust figure on the point mass (``formation evaluate --draws``) counts the
failures over fresh draws; this is the same count flown: each draw is the
scenario with the draw's values written in (the paper's initial-velocity
noise, a drawn lag), flown on its own fleet and simulated on the point mass.
A flight is milliseconds of Python per vehicle step, so draws can fly in
``jobs`` processes; each process is sent the scenario's data (its tree and
source), never a live object, and the result does not depend on ``jobs``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from formation.flight.fleet import FlightSettings


@dataclass
class FlightDraws:
    """One design flown on ``K`` draws.

    Attributes
    ----------
    values : list of dict
        ``{path: value}`` of each draw, in order (K,).
    rows : list of dict
        :meth:`FlightResult.row` of each draw (K,).
    seed : int or None
        The draws' seed (``None`` for explicit samples).
    """

    values: list
    rows: list
    seed: int | None

    def failed(self, key: str = "flown") -> np.ndarray:
        """Which draws failed a check or never settled (K,) bool; ``key`` ``"flown"`` or ``"point_mass"``."""
        rows = self.rows if key == "flown" else [row["point_mass"] for row in self.rows]
        return np.array([row["failure"] is not None or not row["settled"] for row in rows])

    def summary(self) -> dict:
        """Failures and settling statistics, flown and point mass, as JSON-ready values."""
        out = {"draws": len(self.rows), "seed": self.seed}
        for key in ("flown", "point_mass"):
            failed = self.failed(key)
            rows = self.rows if key == "flown" else [row["point_mass"] for row in self.rows]
            settling = np.array([row["settling_time"] for row in rows], dtype=float)[~failed]
            closest = min(row["min_agent_distance"] for row in rows)
            clearance = min(row["min_obstacle_distance"] for row in rows)
            out[key] = {"failures": int(failed.sum()),
                        "mean_settling_time": float(settling.mean()) if len(settling) else None,
                        "worst_settling_time": float(settling.max()) if len(settling) else None,
                        "min_agent_distance": float(closest),
                        "min_obstacle_distance": float(clearance)}
        return out


def fly_draws(scenario, design=None, settings: FlightSettings | None = None,
              draws: int | None = None, seed: int | None = None, jobs: int = 1) -> FlightDraws:
    """Fly ``design`` on ``draws`` draws of ``scenario``'s uncertainty section.

    Parameters
    ----------
    scenario : Scenario
        With an ``uncertainty`` section.
    design : array_like, shape (n_design,), optional
        Raw design vector (default: the scenario's initial point).
    settings : FlightSettings, optional
        As :func:`formation.flight.fly`.
    draws, seed : int, optional
        Number of draws and their seed (default: the section's), the draws
        :func:`formation.evaluate` would simulate.
    jobs : int
        Processes flying draws at once.

    Returns
    -------
    FlightDraws

    Raises
    ------
    RobustError
        The scenario has no uncertainty section.
    FlightError, ScenarioError, DesignError
        As :func:`formation.flight.fly`; a draw that makes the scenario invalid.
    """
    from formation.flight.errors import require_rotorpy
    from formation.robust.evaluation import check_robust
    from formation.scenario.loading import require_scenario
    from formation.scenario.uncertainty import apply_draw

    scenario = require_scenario(scenario)
    check_robust(scenario, "fly --draws")
    require_rotorpy()
    vector = scenario.design.as_batch(design)[0]
    values = scenario.uncertainty.sample(draws, seed)
    tasks = [(apply_draw(scenario.tree, draw), scenario.source, vector, settings) for draw in values]
    if jobs <= 1 or len(tasks) <= 1:
        rows = [_fly_one(*task) for task in tasks]
    else:
        import multiprocessing
        from concurrent.futures import ProcessPoolExecutor

        with ProcessPoolExecutor(min(jobs, len(tasks)),
                                 mp_context=multiprocessing.get_context("spawn")) as pool:
            rows = list(pool.map(_fly_one, *zip(*tasks)))
    return FlightDraws(values, rows, scenario.uncertainty.seed_of(seed))


def _fly_one(tree: dict, source, design: np.ndarray, settings) -> dict:
    """One draw: build its scenario from data and fly it; the JSON-ready row."""
    from formation.flight.flying import fly
    from formation.scenario.loading import build

    return fly(build(tree, source), design, settings).row(0)
