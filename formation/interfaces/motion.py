"""The motion contracts: the agents' dynamics, the virtual leader, the obstacles
(:mod:`formation.interfaces`)."""

from __future__ import annotations

from abc import ABC, abstractmethod
from typing import ClassVar

import numpy as np

from formation.interfaces.component import Component, Params


class Dynamics(Component, ABC):
    """The agents' motion model: advances positions and velocities by one step.

    Must not know controllers, obstacles or the leader: it maps state and a
    zero-order-held input to the next state.

    A subclass implements :meth:`step` (what the engine runs) and, for the
    stability analysis (``formation analyze``, the stability pre-filter),
    :meth:`derivative`: the continuous-time model that :meth:`step`
    discretises. :meth:`derivative_jacobian` is optional (the analysis
    differentiates :meth:`derivative` numerically without it). Each receives
    ``params``: the dynamics' tunable parameters (a drag or a mass a design
    may set, ``sets: dynamics.NAME``), one value per candidate.
    """

    @abstractmethod
    def step(self, positions: np.ndarray, velocities: np.ndarray, acceleration: np.ndarray,
             dt: float, params: Params) -> tuple[np.ndarray, np.ndarray]:
        """Advance by ``dt`` with ``acceleration`` held constant.

        Parameters
        ----------
        positions, velocities, acceleration : ndarray, shape (B, A, D)
        dt : float
            Step in s.
        params : mapping of str to ndarray (B,)
            Every tunable parameter, per candidate (row ``b`` is candidate
            ``b``'s); read these, not the attributes.

        Returns
        -------
        positions, velocities : ndarray, shape (B, A, D)
            New arrays; the inputs are left untouched.
        """

    def derivative(self, positions: np.ndarray, velocities: np.ndarray,
                   acceleration: np.ndarray, params: Params) -> tuple[np.ndarray, np.ndarray]:
        """Continuous-time right-hand side: the model :meth:`step` integrates.

        The analysis linearises this (and its Jacobian) round the formation's
        equilibrium; the sampled-loop verdict uses :meth:`step` itself. The
        default raises ``NotImplementedError``: the engine does not need it,
        the analysis does.

        Parameters
        ----------
        positions, velocities, acceleration : ndarray, shape (B, A, D)
            State and the commanded (limited) acceleration, m, m/s, m/s^2.
        params : mapping of str to ndarray (B,)
            Every tunable parameter, per candidate, as :meth:`step` gets them.

        Returns
        -------
        dr_dt, dv_dt : ndarray, shape (B, A, D)
            Time derivatives of positions (m/s) and velocities (m/s^2).
        """
        raise NotImplementedError(f"dynamics {self.display_name()} defines no derivative(): the "
                                  f"stability analysis needs its continuous-time model")

    def derivative_jacobian(self, positions: np.ndarray, velocities: np.ndarray,
                            acceleration: np.ndarray,
                            params: Params) -> tuple[np.ndarray, np.ndarray] | None:
        """Optional analytic derivative of :meth:`derivative` (used by ``formation.analysis``).

        With ``n = A * D`` and each candidate's state flattened as
        ``x = [positions.reshape(n), velocities.reshape(n)]`` (row-major over
        agents then axes) and its input as ``u = acceleration.reshape(n)``.
        ``params`` as for :meth:`derivative`.

        Returns
        -------
        (d_state, d_input) : tuple of ndarray, shapes (B, 2n, 2n) and (B, 2n, n), or None
            ``d_state[b] = d [dr/dt, dv/dt] / d x``, ``d_input[b] = d [dr/dt, dv/dt] / d u``.
            ``None`` (the default): the analysis uses central differences of
            :meth:`derivative` instead.
        """
        return None


class StatefulDynamics(Dynamics):
    """A motion model with internal state per agent: an actuator that lags the command, an
    attitude loop, a motor.

    A subclass sets nothing new and implements :meth:`internal_size`, :meth:`step` (with the
    internal state), :meth:`derivative` (with it) and :meth:`steady_internal`. The engine
    keeps the internal state from step to step, zero at the start, and compacts it with the
    batch; the point-mass contract's ``step(r, v, u, dt, params)`` is replaced by the one
    below. The compiled loop keeps it in the dynamics' ``Packed.state``: the first ``A * K``
    floats, agent-major (``state[i * K + k]``), then whatever the kernels keep of their own.

    The command the controller computes (``StepContext.acceleration``) is what the vehicle is
    asked for; what it achieves is in the internal state and shows in the next velocities.
    """

    @abstractmethod
    def internal_size(self, dim: int) -> int:
        """``K``: internal floats per agent in ``dim`` (2 or 3) dimensions."""

    @abstractmethod
    def step(self, positions: np.ndarray, velocities: np.ndarray, acceleration: np.ndarray,
             dt: float, params: Params,
             internal: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Advance by ``dt`` with the command ``acceleration`` held constant.

        Parameters
        ----------
        positions, velocities, acceleration : ndarray, shape (B, A, D)
        dt : float
            Step in s.
        params : mapping of str to ndarray (B,)
            Every tunable parameter, per candidate.
        internal : ndarray, shape (B, A, K)
            The internal state at the start of the step (zero at the run's start).

        Returns
        -------
        positions, velocities : ndarray, shape (B, A, D)
        internal : ndarray, shape (B, A, K)
            New arrays; the inputs are left untouched.
        """

    def derivative(self, positions: np.ndarray, velocities: np.ndarray,
                   acceleration: np.ndarray, params: Params,
                   internal: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Continuous-time right-hand side with the internal state: ``(dr/dt, dv/dt, dinternal/dt)``,
        shapes (B, A, D), (B, A, D), (B, A, K). The default raises ``NotImplementedError``."""
        raise NotImplementedError(f"dynamics {self.display_name()} defines no derivative(): the "
                                  f"stability analysis needs its continuous-time model")

    def derivative_jacobian(self, positions, velocities, acceleration, params, internal=None):
        """Not used for stateful dynamics: the analysis differentiates :meth:`derivative`."""
        return None

    def steady_internal(self, velocities: np.ndarray, acceleration: np.ndarray,
                        params: Params) -> np.ndarray:
        """The internal state at rest under a held command, (B, A, K) (the analysis linearises
        round it). The default raises ``NotImplementedError``."""
        raise NotImplementedError(f"dynamics {self.display_name()} defines no steady_internal(): "
                                  f"the stability analysis needs its rest state")


class Leader(Component, ABC):
    """The virtual leader's trajectory, a function of time only."""

    @abstractmethod
    def state(self, t: float, batch: int) -> tuple[np.ndarray, np.ndarray]:
        """Position (m) and velocity (m/s) at time ``t``, each shape (B, D)."""


class Obstacle(Component, ABC):
    """Geometry of one obstacle: a core (a point for a circle) and a radius.

    The surface lies at the radius from the core, so clearance is core
    distance minus the radius. Subclasses set ``self.radius`` (m), the
    scenario's value; one whose radius is a tunable parameter gives every
    candidate's in :meth:`radius_of`. The geometry may depend on time (a
    moving obstacle: ``moves = True``); every method gets the time ``t`` and
    the obstacle's tunable parameters per candidate, ``params``.
    """

    radius: float
    #: the geometry depends on time (``measure`` reads ``t``); traces are then measured row by row
    moves: ClassVar[bool] = False

    @abstractmethod
    def measure(self, positions: np.ndarray, t: float,
                params: Params) -> tuple[np.ndarray, np.ndarray]:
        """Core distance and outward unit direction for points at time ``t``.

        Parameters
        ----------
        positions : ndarray, shape (B, N, D)
        t : float
            Time in s.
        params : mapping of str to ndarray (B,)
            Every tunable parameter, per candidate.

        Returns
        -------
        distance : ndarray, shape (B, N)
        direction : ndarray, shape (B, N, D)
        """

    def radius_of(self, params: Params, batch: int) -> np.ndarray:
        """Every candidate's core-to-surface distance, m, shape (B,); constant over a run.

        The default is ``self.radius`` for every candidate; an obstacle with
        a tunable radius returns ``params["radius"]``.
        """
        return np.full(batch, float(self.radius))

    def passed(self, position: np.ndarray, velocity: np.ndarray, t: float,
               params: Params) -> np.ndarray:
        """Whether a mover at ``position`` with ``velocity`` (B, D) is past the obstacle at ``t``.

        Default: the angle between the core-to-mover direction and the
        velocity is below 90 degrees, which for a fixed obstacle is "its
        distance from the core grows". A moving obstacle overrides it with
        the velocity relative to the core. Returns (B,) bool.
        """
        _, direction = self.measure(position[:, None, :], t, params)
        return np.sum(direction[:, 0, :] * velocity, axis=-1) > 0.0

    def measure_trace(self, positions: np.ndarray, times: np.ndarray,
                      params: Params) -> tuple[np.ndarray, np.ndarray]:
        """:meth:`measure` over a recorded run: row ``k`` of ``positions`` at ``times[k]``.

        Parameters
        ----------
        positions : ndarray, shape (T, N, D)
        times : ndarray, shape (T,)
        params : mapping of str to ndarray (T,)
            The run's tunables, one row per recorded step.

        Returns
        -------
        distance : ndarray, shape (T, N)
        direction : ndarray, shape (T, N, D)
        """
        times = np.asarray(times, dtype=np.float64)
        if not self.moves:
            return self.measure(positions, float(times[0]) if len(times) else 0.0, params)
        rows = [self.measure(positions[k:k + 1], float(t), _row_of(params, k))
                for k, t in enumerate(times)]
        if not rows:
            return self.measure(positions, 0.0, params)
        return (np.concatenate([d for d, _ in rows], axis=0),
                np.concatenate([u for _, u in rows], axis=0))

    def passed_trace(self, position: np.ndarray, velocity: np.ndarray, times: np.ndarray,
                     params: Params) -> np.ndarray:
        """:meth:`passed` over a recorded run, (T,) bool (not latched); arguments as
        :meth:`measure_trace`, ``position`` and ``velocity`` (T, D)."""
        times = np.asarray(times, dtype=np.float64)
        if not self.moves:
            return self.passed(position, velocity, float(times[0]) if len(times) else 0.0, params)
        return np.array([bool(self.passed(position[k:k + 1], velocity[k:k + 1], float(t),
                                          _row_of(params, k))[0])
                         for k, t in enumerate(times)], dtype=bool)


def _row_of(params: Params, k: int) -> dict[str, np.ndarray]:
    """Row ``k`` of every array of ``params``, as a batch of one."""
    return {name: values[k:k + 1] for name, values in params.items()}
