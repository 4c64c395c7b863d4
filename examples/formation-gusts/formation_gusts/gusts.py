"""A wind-gust disturbance, as a controller term: seeded, deterministic, per agent.

The gust is added to every agent's acceleration like any term (before the
limits, so the acceleration limit clips it with the command: it models a
disturbance the actuators must absorb). It depends on time and on the
agent's index only, never on the state, so every candidate of a batch sees
the same gusts and a batch equals its runs one by one exactly.
"""

from __future__ import annotations

import math
from typing import ClassVar

import numpy as np

from formation.interfaces import ControllerTerm
from formation.params import Param


class WindGusts(ControllerTerm):
    """Seeded wind gusts: a sum of sinusoids per agent and axis, partly shared by all agents.

    The gust on agent ``i`` along axis ``k`` at time ``t`` is

    ``g_ik(t) = amplitude * (sqrt(correlation) s_0k(t) + sqrt(1 - correlation) s_(i+1)k(t))``

    where each signal ``s_jk(t) = sqrt(2 / M) sum_m sin(2 pi t / T_m + phase_jkm)``
    has unit root-mean-square value: ``M = components`` periods ``T_m``
    spread evenly on a log scale from ``period_min`` to ``period_max``, and
    phases drawn uniformly from ``numpy.random.default_rng([seed, j, k])``.
    ``s_0`` is the part every agent shares (the wind), ``s_(i+1)`` agent
    ``i``'s own turbulence. Before ``start`` the gust is zero; it then ramps
    up over one ``period_min`` (so switching it on is not a step).

    Parameters
    ----------
    amplitude : float, m/s^2
        Root-mean-square gust acceleration per axis (tunable).
    period_min, period_max : float, s
        Shortest and longest gust period.
    components : int, -
        Sinusoids per signal.
    correlation : float, -
        Share of the gust's power common to every agent, in [0, 1].
    start : float, s
        Time at which the gusts begin.
    seed : int, -
        Seed of the phases: the same seed gives the same gusts.
    """

    params = (
        Param("amplitude", "m/s^2", "root-mean-square gust acceleration per axis", 0.05,
              lower=0.0, role="tunable"),
        Param("period_min", "s", "shortest gust period", 2.0, lower=0.0, lower_open=True),
        Param("period_max", "s", "longest gust period", 20.0, lower=0.0, lower_open=True),
        Param("components", "-", "sinusoids per signal", 6, kind="int", lower=1, upper=64),
        Param("correlation", "-", "share of the gust power common to all agents", 0.5,
              lower=0.0, upper=1.0),
        Param("start", "s", "time at which the gusts begin", 0.0, lower=0.0),
        Param("seed", "-", "seed of the gust phases", 0, kind="int", lower=0),
    )
    #: configurations formation.testing checks
    conformance_params: ClassVar = [{}, {"components": 1, "correlation": 1.0, "start": 0.05,
                                         "period_min": 0.5, "period_max": 0.5, "seed": 7}]

    def validate(self):
        if self.period_max < self.period_min:
            raise ValueError(f"period_max: expected at least period_min = {self.period_min:g} s, "
                             f"got {self.period_max:g}")
        self._phases: dict = {}

    def periods(self) -> np.ndarray:
        """The ``components`` periods in s, log-spaced from ``period_min`` to ``period_max``."""
        return np.geomspace(self.period_min, self.period_max, self.components)

    def phases(self, agents: int, dim: int) -> np.ndarray:
        """Phases (rad) of signals 0 (shared) to ``agents``, shape (agents + 1, dim, components)."""
        key = (agents, dim)
        if key not in self._phases:
            table = np.empty((agents + 1, dim, self.components))
            for j in range(agents + 1):
                for k in range(dim):
                    rng = np.random.default_rng([self.seed, j, k])
                    table[j, k] = rng.uniform(0.0, 2.0 * math.pi, self.components)
            table.setflags(write=False)
            self._phases[key] = table
        return self._phases[key]

    def gust(self, t: float, agents: int, dim: int) -> np.ndarray:
        """Unit-amplitude gusts at time ``t`` (s), shape (agents, dim)."""
        if t < self.start:
            return np.zeros((agents, dim))
        angle = 2.0 * math.pi * t / self.periods() + self.phases(agents, dim)
        signals = math.sqrt(2.0 / self.components) * np.sum(np.sin(angle), axis=-1)
        shared = math.sqrt(self.correlation) * signals[0]
        own = math.sqrt(1.0 - self.correlation) * signals[1:]
        ramp = min(1.0, (t - self.start) / self.period_min)
        return ramp * (shared[None, :] + own)

    def acceleration(self, ctx, params):
        batch, agents, dim = ctx.positions.shape
        gust = self.gust(ctx.t, agents, dim)
        return params["amplitude"][:, None, None] * gust[None, :, :]
