"""The observing contracts: failure checks, metrics, settling metrics
(:mod:`formation.interfaces`)."""

from __future__ import annotations

from abc import ABC, abstractmethod
from typing import ClassVar, Mapping

import numpy as np

from formation.interfaces.component import Component, Params
from formation.interfaces.context import StepContext


class FailureCheck(Component, ABC):
    """A condition that ends a candidate's run as infeasible.

    Sets class attribute ``reason``: the failure string reported to users.
    """

    reason: ClassVar[str] = "failure"

    @abstractmethod
    def failed(self, ctx: StepContext) -> np.ndarray:
        """Bool array (B,): this candidate violates the condition at this step."""

    def margin(self, metrics: Mapping[str, np.ndarray]) -> np.ndarray | None:
        """A continuous constraint ``g <= 0`` from the run's final metrics, or ``None``.

        Optimisers that see failures as constraints use it instead of the
        bare pass/fail; ``g > 0`` must hold for every run this check fails.
        """
        return None


class Metric(Component, ABC):
    """A streaming per-candidate figure of merit.

    Sets ``result_name`` (the key in results), ``unit`` and ``sense``
    (``"min"`` or ``"max"``: which way is better). ``update`` sees every
    observed step once; ``value`` reads the final figure from ``state``.
    A metric with ``stops = True`` is a settling metric: ``done`` says when
    a candidate's outcome is known so the engine may stop it.
    """

    result_name: ClassVar[str] = ""
    unit: ClassVar[str] = "-"
    sense: ClassVar[str] = "min"
    stops: ClassVar[bool] = False

    @abstractmethod
    def update(self, ctx: StepContext, params: Params, state: dict[str, np.ndarray], dt: float) -> None:
        """Fold one observed step into ``state`` (in place)."""

    def value(self, state: dict[str, np.ndarray]) -> np.ndarray:
        """Final value per candidate, shape (B,)."""
        return state["value"]

    def done(self, state: dict[str, np.ndarray]) -> np.ndarray:
        """Bool (B,): the outcome is known and the run may stop."""
        return np.zeros(len(state["value"]), dtype=bool)


class SettlingMetric(Metric, ABC):
    """A metric that decides when a run has settled; ``value`` is the time in s.

    ``error(positions, velocities, leader_position, leader_velocity)`` gives
    the formation error signal
    that is compared with the tolerance; it is also used to plot the error over
    a recorded run.
    """

    stops = True
    unit = "s"

    def partial(self, state: dict[str, np.ndarray]) -> np.ndarray:
        """Settling time counted so far, (B,): defined even when not settled.

        Used to censor runs (a time cap stops a candidate once this reaches
        the cap) and as the objective of failed or never-settled runs when an
        optimiser sees failures as constraints. Never decreases.
        """
        return np.where(np.isnan(self.value(state)), 0.0, self.value(state))

    @abstractmethod
    def error(self, positions: np.ndarray, velocities: np.ndarray, leader_position: np.ndarray,
              leader_velocity: np.ndarray) -> np.ndarray:
        """Formation error, shape ``(...,)`` for arrays ``(..., A, D)`` / ``(..., D)``."""
