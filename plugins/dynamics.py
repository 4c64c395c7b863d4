"""Agent motion models: the point mass, and the point mass behind a first-order actuator lag."""

from __future__ import annotations

import math
from typing import ClassVar

import numpy as np

from formation.interfaces import Dynamics, StatefulDynamics, column
from formation.kernels import DynamicsKernels, NoKernel, Packed
from formation.params import Param


class DoubleIntegrator(Dynamics):
    """Point mass in 2-D or 3-D: ``r' = v``, ``v' = u - drag * v``.

    Parameters
    ----------
    integrator : {"zoh", "rk4"}
        ``zoh``: the exact update for an input held over the step
        (``r += v dt + u dt^2 / 2``, ``v += u dt`` without drag).
        ``rk4``: classical fourth-order Runge-Kutta with the input held; on
        the drag-free model it equals ``zoh`` up to rounding.
    drag : float, 1/s
        Linear drag coefficient; 0 (the paper) for none. Tunable: a design
        may set it per candidate (``sets: dynamics.drag``).
    """

    params = (
        Param("integrator", "-", "zoh: exact held-input update; rk4: Runge-Kutta 4", "zoh",
              kind="str", choices=("zoh", "rk4")),
        Param("drag", "1/s", "linear drag coefficient (0: none)", 0.0, lower=0.0,
              role="tunable"),
    )
    #: configurations formation.testing checks
    conformance_params: ClassVar = [{}, {"integrator": "rk4"}, {"drag": 0.5},
                                    {"integrator": "rk4", "drag": 0.5}]

    kernels = DynamicsKernels(step="formation.plugins.dynamics_kernels:double_integrator",
                              start="formation.plugins.dynamics_kernels:hold_coefficients")

    def kernel_pack(self, layout):
        """(integrator, dt, dt/2, dt/6, dt^2/2); ``state``: the candidate's exact-hold coefficients
        (decay, phi1, phi2), computed from its drag by the ``start`` kernel as :meth:`step` does."""
        dt = float(layout.dt)
        if self.integrator not in ("zoh", "rk4"):
            raise NoKernel(f"integrator={self.integrator!r}")
        kind = 2.0 if self.integrator == "rk4" else 0.0
        return Packed([kind, dt, 0.5 * dt, dt / 6.0, dt * dt / 2.0], state=3)

    @property
    def conformance_dissipative(self) -> bool:
        """With drag, zero input does not keep velocity (read by formation.testing)."""
        return self.drag > 0.0

    def step(self, positions, velocities, acceleration, dt, params):
        drag = np.asarray(params["drag"], dtype=np.float64)
        if self.integrator == "rk4":
            return self._rk4(positions, velocities, acceleration, dt, column(drag))
        if not drag.any():                       # every candidate drag-free
            return (positions + velocities * dt + acceleration * (dt * dt / 2.0),
                    velocities + acceleration * dt)
        decay, phi1, phi2 = (column(c) for c in hold_coefficients(drag, dt))
        return (positions + velocities * phi1 + acceleration * phi2,
                velocities * decay + acceleration * phi1)

    def derivative(self, positions, velocities, acceleration, params):
        """``(v, u - drag * v)``: the model both integrators discretise."""
        return velocities, acceleration - column(np.asarray(params["drag"])) * velocities

    def derivative_jacobian(self, positions, velocities, acceleration, params):
        batch, agents, dim = positions.shape
        n = agents * dim
        eye = np.eye(n)
        drag = np.broadcast_to(np.asarray(params["drag"], dtype=np.float64), (batch,))
        d_state = np.zeros((batch, 2 * n, 2 * n))
        d_state[:, :n, n:] = eye
        d_state[:, n:, n:] = -drag[:, None, None] * eye
        d_input = np.zeros((batch, 2 * n, n))
        d_input[:, n:, :] = eye
        return d_state, d_input

    def _rk4(self, r, v, u, dt, c):
        def f(vel):
            return vel, u - c * vel

        k1r, k1v = f(v)
        k2r, k2v = f(v + 0.5 * dt * k1v)
        k3r, k3v = f(v + 0.5 * dt * k2v)
        k4r, k4v = f(v + dt * k3v)
        return (r + dt / 6.0 * (k1r + 2.0 * k2r + 2.0 * k3r + k4r),
                v + dt / 6.0 * (k1v + 2.0 * k2v + 2.0 * k3v + k4v))


def hold_coefficients(drag: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The exact held-input update's coefficients of every candidate's drag.

    ``r' = r + v phi1 + u phi2``, ``v' = v decay + u phi1`` with ``decay =
    exp(-c dt)``, ``phi1 = (1 - decay) / c`` (the integral of ``e^{-c s}``
    over the step) and ``phi2 = (dt - phi1) / c``; a drag-free candidate gets
    ``(1, dt, dt^2 / 2)``, whose update is the drag-free one bit for bit.
    Each distinct drag is computed once with :func:`math.exp` (numpy's
    ``exp`` may differ from it, and from the compiled kernel, in the last bit).

    Parameters
    ----------
    drag : ndarray, shape (B,)
        1/s.
    dt : float
        s.

    Returns
    -------
    decay, phi1, phi2 : ndarray, shape (B,) each
    """
    def coefficients(c: float) -> tuple[float, float, float]:
        if c == 0.0:
            return 1.0, dt, dt * dt / 2.0
        decay = math.exp(-c * dt)
        phi1 = (1.0 - decay) / c
        return decay, phi1, (dt - phi1) / c

    return per_distinct(drag, coefficients)


def per_distinct(values: np.ndarray, coefficients) -> tuple[np.ndarray, ...]:
    """``coefficients(value) -> tuple`` computed once per distinct value of ``values`` (B,), in
    Python floats (as the kernels compute them), and gathered back per candidate.

    Returns
    -------
    tuple of ndarray, shape (B,) each
        One array per element of the tuple ``coefficients`` returns.
    """
    distinct, inverse = np.unique(np.asarray(values, dtype=np.float64), return_inverse=True)
    table = np.array([coefficients(v) for v in distinct.tolist()], dtype=np.float64)
    rows = table[inverse.reshape(-1)]
    return tuple(rows[:, j] for j in range(rows.shape[1]))


class FirstOrderLag(StatefulDynamics):
    """Point mass whose achieved acceleration lags the command: ``r' = v``, ``v' = a``,
    ``a' = (u - a) / tau`` per axis (a motor or attitude loop's first-order response).

    The achieved acceleration ``a`` is the internal state (``K = D`` per agent), zero at the
    start. The update is exact for a command held over the step: with ``e = exp(-dt / tau)``
    and ``delta = a - u``,
    ``a+ = u + delta e``, ``v+ = v + u dt + delta tau (1 - e)``,
    ``r+ = r + v dt + u dt^2 / 2 + delta tau (dt - tau (1 - e))``.
    ``tau = 0`` is the drag-free double integrator, bit for bit.

    Parameters
    ----------
    tau : float, s
        Time constant of the lag (63 % of a step in ``tau``). Tunable: a robust study may
        draw it (``uncertainty: dynamics.tau``), a design may set it.
    """

    params = (
        Param("tau", "s", "time constant of the actuator lag (0: none)", 0.1, lower=0.0,
              role="tunable"),
    )
    conformance_params: ClassVar = [{}, {"tau": 0.0}, {"tau": 0.45}]

    kernels = DynamicsKernels(step="formation.plugins.dynamics_kernels:first_order_lag",
                              start="formation.plugins.dynamics_kernels:lag_coefficients")

    def internal_size(self, dim):
        return dim

    def kernel_pack(self, layout):
        """(dt, dt^2/2); ``state``: the achieved accelerations (A * D), then the candidate's
        (e, tau (1 - e), tau (dt - tau (1 - e))), written by the ``start`` kernel."""
        dt = float(layout.dt)
        return Packed([dt, dt * dt / 2.0], state=layout.agents * layout.dim + 3)

    @property
    def conformance_dissipative(self) -> bool:
        """With a lag, zero command does not keep the velocity (the lag's state unwinds)."""
        return self.tau > 0.0

    def step(self, positions, velocities, acceleration, dt, params, internal):
        decay, lag_v, lag_r = (column(c) for c in lag_coefficients(params["tau"], dt))
        delta = internal - acceleration
        return (positions + velocities * dt + acceleration * (dt * dt / 2.0) + delta * lag_r,
                velocities + acceleration * dt + delta * lag_v,
                acceleration + delta * decay)

    def derivative(self, positions, velocities, acceleration, params, internal):
        """``(v, a, (u - a) / tau)``; with ``tau = 0`` the lag is gone: ``(v, u, 0)``."""
        tau = column(np.asarray(params["tau"], dtype=np.float64))
        lagged = tau > 0.0
        rate = np.where(lagged, (acceleration - internal) / np.where(lagged, tau, 1.0), 0.0)
        return velocities, np.where(lagged, internal, acceleration), rate

    def steady_internal(self, velocities, acceleration, params):
        """At rest under a held command the lag has caught up: ``a = u``."""
        return np.array(acceleration, dtype=np.float64)


def lag_coefficients(tau: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Every candidate's ``(e, tau (1 - e), tau (dt - tau (1 - e)))``, ``e = exp(-dt / tau)``.

    Each distinct ``tau`` is computed once with :func:`math.exp`, as the ``start`` kernel does;
    ``tau = 0`` gives ``(0, 0, 0)``: the double integrator.

    Parameters
    ----------
    tau : ndarray, shape (B,)
        s.
    dt : float
        s.

    Returns
    -------
    decay, lag_v, lag_r : ndarray, shape (B,) each
    """
    def coefficients(t: float) -> tuple[float, float, float]:
        if t <= 0.0:
            return 0.0, 0.0, 0.0
        decay = math.exp(-dt / t)
        lag_v = t * (1.0 - decay)
        return decay, lag_v, t * (dt - lag_v)

    return per_distinct(tau, coefficients)
