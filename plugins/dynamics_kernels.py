"""Kernels of :class:`formation.plugins.dynamics.DoubleIntegrator` (zero-order hold, with or
without drag, or RK4) and :class:`~formation.plugins.dynamics.FirstOrderLag`, on the contract
of :mod:`formation.kernels`.

``data``: the integrator (0 zoh, 2 rk4), then dt, RK4's dt/2 and dt/6, and dt^2/2,
computed by :meth:`DoubleIntegrator.kernel_pack` exactly as its numpy method
does; ``tune``: the candidate's drag; ``state``: its exact-hold coefficients
(decay, phi1, phi2), written once by :func:`hold_coefficients` as
:func:`formation.plugins.dynamics.hold_coefficients` computes them.
"""

from __future__ import annotations

import math

from formation.kernels import kernel

ZOH, RK4 = 0.0, 2.0
KIND, DT, HALF_DT, SIXTH_DT, DT2_HALF = range(5)
DECAY, PHI1, PHI2 = range(3)


@kernel
def hold_coefficients(data, tune, state):
    """Once per candidate: ``exp(-c dt)``, ``(1 - decay) / c``, ``(dt - phi1) / c`` of its drag
    ``c = tune[0]``, if it has drag (the zoh update reads them)."""
    c = tune[0]
    if data[KIND] != ZOH or c == 0.0:
        return
    dt = data[DT]
    decay = math.exp(-c * dt)
    phi1 = (1.0 - decay) / c
    state[DECAY] = decay
    state[PHI1] = phi1
    state[PHI2] = (dt - phi1) / c


@kernel
def double_integrator(data, tune, state, dt, r, v, a, r_next, v_next):
    """Every agent's next position and velocity with ``a`` held over ``dt``."""
    n_agents, dim = r.shape
    kind = data[KIND]
    c = tune[0]
    for i in range(n_agents):
        for d in range(dim):
            ri, vi, ui = r[i, d], v[i, d], a[i, d]
            if kind == ZOH and c == 0.0:
                r_next[i, d] = ri + vi * dt + ui * data[DT2_HALF]
                v_next[i, d] = vi + ui * dt
            elif kind == ZOH:
                r_next[i, d] = ri + vi * state[PHI1] + ui * state[PHI2]
                v_next[i, d] = vi * state[DECAY] + ui * state[PHI1]
            else:
                half = data[HALF_DT]
                k1r = vi
                k1v = ui - c * vi
                k2r = vi + half * k1v
                k2v = ui - c * k2r
                k3r = vi + half * k2v
                k3v = ui - c * k3r
                k4r = vi + dt * k3v
                k4v = ui - c * k4r
                sixth = data[SIXTH_DT]
                r_next[i, d] = ri + sixth * (k1r + 2.0 * k2r + 2.0 * k3r + k4r)
                v_next[i, d] = vi + sixth * (k1v + 2.0 * k2v + 2.0 * k3v + k4v)


LAG_DT, LAG_DT2_HALF = range(2)


@kernel
def lag_coefficients(data, tune, state):
    """Once per candidate, after the A * D achieved accelerations: ``e = exp(-dt / tau)``,
    ``tau (1 - e)``, ``tau (dt - tau (1 - e))`` of its ``tau = tune[0]`` (zero if ``tau = 0``)."""
    tau = tune[0]
    base = state.shape[0] - 3
    if tau > 0.0:
        dt = data[LAG_DT]
        decay = math.exp(-dt / tau)
        lag_v = tau * (1.0 - decay)
        state[base] = decay
        state[base + 1] = lag_v
        state[base + 2] = tau * (dt - lag_v)


@kernel
def first_order_lag(data, tune, state, dt, r, v, a, r_next, v_next):
    """Every agent's next position, velocity and achieved acceleration (``state[i * D + d]``)
    with the command ``a`` held over ``dt``, as :meth:`FirstOrderLag.step`."""
    n_agents, dim = r.shape
    base = state.shape[0] - 3
    decay, lag_v, lag_r = state[base], state[base + 1], state[base + 2]
    for i in range(n_agents):
        for d in range(dim):
            k = i * dim + d
            u = a[i, d]
            delta = state[k] - u
            r_next[i, d] = r[i, d] + v[i, d] * dt + u * data[LAG_DT2_HALF] + delta * lag_r
            v_next[i, d] = v[i, d] + u * dt + delta * lag_v
            state[k] = u + delta * decay
