"""The control contracts: controller terms, gain schedules, actuation limits, the safety
filter (:mod:`formation.interfaces`)."""

from __future__ import annotations

from abc import ABC, abstractmethod
from typing import ClassVar

import numpy as np

from formation.interfaces.component import Component, Params
from formation.interfaces.context import StepContext
from formation.interfaces.motion import Dynamics


class ControllerTerm(Component, ABC):
    """One additive acceleration term of the formation controller.

    Declares its weights as ``Param(role="gain")``; the engine passes the gains
    of the active mode in ``params``. The sign convention is the term's own:
    the returned array is added to the command as it is.
    """

    @abstractmethod
    def acceleration(self, ctx: StepContext, params: Params) -> np.ndarray:
        """Acceleration contribution in m/s^2, shape (B, A, D)."""

    def jacobian(self, ctx: StepContext, params: Params) -> tuple[np.ndarray, np.ndarray] | None:
        """Optional analytic derivative of :meth:`acceleration` (used by ``formation.analysis``).

        The derivative of this term's contribution with respect to every
        agent's position and velocity, the leader and the obstacles held
        fixed: ``d_r[b, i, k, j, l] = d acceleration[b, i, k] / d positions[b, j, l]``
        (1/s^2) and likewise ``d_v`` for velocities (1/s).

        Returns
        -------
        (d_r, d_v) : tuple of ndarray, each shape (B, A, D, A, D), or None
            ``None`` (the default) means "no analytic derivative here": the
            analysis differentiates :meth:`acceleration` numerically instead.
            A term may return ``None`` for a context it cannot differentiate
            (a geometry it does not know) and arrays otherwise.
        """
        return None

    def ring_acceleration(self, radius: np.ndarray, agents: int, params: Params) -> np.ndarray | None:
        """Optional closed form: this term's outward push on a regular ring round the leader.

        The ring: ``agents`` agents evenly spaced on a circle of ``radius``
        round the leader, all moving with the leader's velocity, no obstacle
        in play. A term implements this when, on such a ring, its
        contribution on every agent is the same radial push (no tangential
        part), so that the ring stays a candidate equilibrium. The analysis
        reports the radius at which the terms' pushes balance beside the
        equilibrium it solves for; a scenario with one term returning
        ``None`` gets no closed form (its equilibrium is still solved).

        Parameters
        ----------
        radius : ndarray, shape (B,)
            Ring radius, m.
        agents : int
        params : mapping of str to ndarray (B,)
            The term's tunables and gains, as :meth:`acceleration` receives them.

        Returns
        -------
        ndarray, shape (B,), or None
            Outward radial acceleration, m/s^2 (negative pulls inward);
            ``None`` (the default) when the term has no such closed form.
        """
        return None


class StatefulTerm(ControllerTerm):
    """A controller term with per-candidate state: integral action, filters, observers.

    ``init_state(batch)`` returns the term's state, a dict of writable arrays
    each leading with ``batch`` (zero at the start, as the compiled loop's
    ``Packed.state``); the engine keeps it from step to step and compacts it
    with the batch. :meth:`acceleration` updates it in place, once per
    control step, and returns the contribution. The stability analysis
    linearises memoryless terms only and refuses a scenario with one of these.
    """

    @abstractmethod
    def acceleration(self, ctx: StepContext, params: Params, state: dict[str, np.ndarray],
                     dt: float) -> np.ndarray:
        """Update ``state`` for this step and return the contribution, m/s^2, shape (B, A, D).

        Parameters
        ----------
        ctx : StepContext
            The step (``mode`` set; ``acceleration`` and ``saturated`` not yet).
        params : mapping of str to ndarray (B,)
            The term's gains of the active mode and its tunables.
        state : dict of str to ndarray
            The term's own per-candidate state (:meth:`init_state`), updated in place.
        dt : float
            Step in s: the command is held over it.
        """


class GainSchedule(Component, ABC):
    """Chooses which gain mode is active for each candidate.

    Class attribute ``modes`` names the modes in order (``("cruise",
    "avoidance")``); the first is the mode at the start. The scenario's gain
    table has one entry per mode.
    """

    modes: ClassVar[tuple[str, ...]] = ("cruise",)

    @abstractmethod
    def select(self, ctx: StepContext, params: Params, state: dict[str, np.ndarray]) -> np.ndarray:
        """Return the active mode index, shape (B,) int, updating ``state`` in place."""


class Limits(Component, ABC):
    """Actuation limits applied to the summed command before it is used."""

    @abstractmethod
    def limit(self, acceleration: np.ndarray, velocities: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Limit the command.

        Returns
        -------
        acceleration : ndarray, shape (B, A, D)
        saturated : ndarray of bool, shape (B, A)
        """

    def limit_speed(self, velocities: np.ndarray) -> np.ndarray:
        """Speed limit applied after each dynamics step (default: none)."""
        return velocities


class SafetyFilter(Component, ABC):
    """Changes the controller's summed command as little as needed to keep the agents safe.

    Applied by the engine after the controller terms' sum and before the
    limits (``controller.filter`` in a scenario; none by default). The engine
    records on the :class:`StepContext` what it did (``filter_active``,
    ``filter_change``, ``filter_infeasibility``, ``barrier``), so that
    ordinary metrics can read it.

    Class attribute ``report_metrics`` names metric plug-ins (``kind:``)
    that a scenario using the filter measures, added when its ``metrics:``
    section does not list them.
    """

    report_metrics: ClassVar[tuple[str, ...]] = ()

    def attach(self, limits: Limits, dynamics: Dynamics, dt: float) -> None:
        """Read static settings of the components the filter sits between (once, when built).

        Called when the scenario is built, with its limits, dynamics and time
        step. Raise ``ValueError("param_name: expected ...")`` (naming one of
        the filter's parameters when one is to blame) if the filter cannot
        work with them. The default reads nothing.
        """

    @abstractmethod
    def filter(self, ctx: StepContext, acceleration: np.ndarray, params: Params,
               state: dict[str, np.ndarray], dt: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The filtered command.

        Parameters
        ----------
        ctx : StepContext
            The step (``mode`` set; ``acceleration`` and ``saturated`` not yet).
        acceleration : ndarray, shape (B, A, D)
            The nominal command: the terms' sum, m/s^2. Not to be modified.
        params : mapping of str to ndarray (B,)
            The filter's tunable parameters.
        state : dict of str to ndarray
            The filter's own per-candidate state (:meth:`init_state`), in place.
        dt : float
            Step in s: the command is held over it.

        Returns
        -------
        acceleration : ndarray, shape (B, A, D)
            The filtered command, a new array; equal to the nominal one,
            bit for bit, where no barrier asks for a change.
        infeasibility : ndarray, shape (B, A)
            How far from feasible each agent's problem was (0 when feasible).
        barrier : ndarray, shape (B,)
            The lowest barrier value this step.
        """
