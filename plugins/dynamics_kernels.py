"""Kernel of :class:`formation.plugins.dynamics.DoubleIntegrator` (zero-order hold, with or
without drag, or RK4), on the contract of :mod:`formation.kernels`.

``data``: the integrator (0 zoh, 1 zoh with drag, 2 rk4), then drag, the
exact-hold coefficients (decay, phi1, phi2) and RK4's dt/2, dt/6 and dt^2/2,
computed by :meth:`DoubleIntegrator.kernel_pack` exactly as its numpy method does.
"""

from __future__ import annotations

from formation.kernels import kernel

ZOH, ZOH_DRAG, RK4 = 0.0, 1.0, 2.0
KIND, DRAG, DECAY, PHI1, PHI2, HALF_DT, SIXTH_DT, DT2_HALF = range(8)


@kernel
def double_integrator(data, tune, state, dt, r, v, a, r_next, v_next):
    """Every agent's next position and velocity with ``a`` held over ``dt``."""
    n_agents, dim = r.shape
    kind = data[KIND]
    for i in range(n_agents):
        for d in range(dim):
            ri, vi, ui = r[i, d], v[i, d], a[i, d]
            if kind == ZOH:
                r_next[i, d] = ri + vi * dt + ui * data[DT2_HALF]
                v_next[i, d] = vi + ui * dt
            elif kind == ZOH_DRAG:
                r_next[i, d] = ri + vi * data[PHI1] + ui * data[PHI2]
                v_next[i, d] = vi * data[DECAY] + ui * data[PHI1]
            else:
                c = data[DRAG]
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
