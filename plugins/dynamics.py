"""Agent motion models."""

from __future__ import annotations

import math
from typing import ClassVar

import numpy as np

from formation.interfaces import Dynamics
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
        Linear drag coefficient; 0 (the paper) for none.
    """

    params = (
        Param("integrator", "-", "zoh: exact held-input update; rk4: Runge-Kutta 4", "zoh",
              kind="str", choices=("zoh", "rk4")),
        Param("drag", "1/s", "linear drag coefficient (0: none)", 0.0, lower=0.0),
    )
    #: configurations formation.testing checks
    conformance_params: ClassVar = [{}, {"integrator": "rk4"}, {"drag": 0.5},
                                    {"integrator": "rk4", "drag": 0.5}]

    kernels = DynamicsKernels(step="formation.plugins.dynamics_kernels:double_integrator")

    def kernel_pack(self, layout):
        """(integrator, drag, decay, phi1, phi2, dt/2, dt/6, dt^2/2), as :meth:`step` computes them."""
        dt, drag = float(layout.dt), float(self.drag)
        if self.integrator == "rk4":
            kind = 2.0
        elif self.integrator != "zoh":
            raise NoKernel(f"integrator={self.integrator!r}")
        else:
            kind = 0.0 if drag == 0.0 else 1.0
        decay = phi1 = phi2 = 0.0
        if kind == 1.0:
            decay = math.exp(-drag * dt)             # as step()
            phi1 = (1.0 - decay) / drag
            phi2 = (dt - phi1) / drag
        return Packed([kind, drag, decay, phi1, phi2, 0.5 * dt, dt / 6.0, dt * dt / 2.0])

    @property
    def conformance_dissipative(self) -> bool:
        """With drag, zero input does not keep velocity (read by formation.testing)."""
        return self.drag > 0.0

    def step(self, positions, velocities, acceleration, dt):
        if self.integrator == "rk4":
            return self._rk4(positions, velocities, acceleration, dt)
        if self.drag == 0.0:
            return (positions + velocities * dt + acceleration * (dt * dt / 2.0),
                    velocities + acceleration * dt)
        c = self.drag
        decay = math.exp(-c * dt)
        phi1 = (1.0 - decay) / c                 # integral of e^{-c s} over the step
        phi2 = (dt - phi1) / c                   # integral of phi1(s)
        return (positions + velocities * phi1 + acceleration * phi2,
                velocities * decay + acceleration * phi1)

    def derivative(self, positions, velocities, acceleration):
        """``(v, u - drag * v)``: the model both integrators discretise."""
        return velocities, acceleration - self.drag * velocities

    def derivative_jacobian(self, positions, velocities, acceleration):
        batch, agents, dim = positions.shape
        n = agents * dim
        eye = np.eye(n)
        d_state = np.zeros((batch, 2 * n, 2 * n))
        d_state[:, :n, n:] = eye
        d_state[:, n:, n:] = -self.drag * eye
        d_input = np.zeros((batch, 2 * n, n))
        d_input[:, n:, :] = eye
        return d_state, d_input

    def _rk4(self, r, v, u, dt):
        c = self.drag

        def f(vel):
            return vel, u - c * vel

        k1r, k1v = f(v)
        k2r, k2v = f(v + 0.5 * dt * k1v)
        k3r, k3v = f(v + 0.5 * dt * k2v)
        k4r, k4v = f(v + dt * k3v)
        return (r + dt / 6.0 * (k1r + 2.0 * k2r + 2.0 * k3r + k4r),
                v + dt / 6.0 * (k1v + 2.0 * k2v + 2.0 * k3v + k4v))
