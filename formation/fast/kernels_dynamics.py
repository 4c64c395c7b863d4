"""Kernel of the dynamics: the double integrator (zero-order hold, with or without drag,
or RK4), then the speed limit, as :class:`formation.plugins.dynamics.DoubleIntegrator`
and :class:`formation.plugins.limits.NormClip` compute them."""

from __future__ import annotations

import math

from .codes import (DYN_ZOH, DYN_ZOH_DRAG, F_DECAY, F_DRAG, F_DT, F_DT2_HALF, F_HALF_DT,
                    F_MAX_SPEED, F_PHI1, F_PHI2, F_SIXTH_DT, I_DYN, I_HAS_SPEED)
from .jit import INLINE, kernel


@kernel(INLINE)
def _propagate(r, v, a, ipar, fpar, rn, vn):
    """Dynamics step then speed limit; ``rn``/``vn`` may alias ``r``/``v``."""
    n_agents, dim = r.shape
    kind = ipar[I_DYN]
    dt = fpar[F_DT]
    for i in range(n_agents):
        for d in range(dim):
            ri, vi, ui = r[i, d], v[i, d], a[i, d]
            if kind == DYN_ZOH:
                rn[i, d] = ri + vi * dt + ui * fpar[F_DT2_HALF]
                vn[i, d] = vi + ui * dt
            elif kind == DYN_ZOH_DRAG:
                rn[i, d] = ri + vi * fpar[F_PHI1] + ui * fpar[F_PHI2]
                vn[i, d] = vi * fpar[F_DECAY] + ui * fpar[F_PHI1]
            else:  # DYN_RK4
                c = fpar[F_DRAG]
                half = fpar[F_HALF_DT]
                k1r = vi
                k1v = ui - c * vi
                k2r = vi + half * k1v
                k2v = ui - c * k2r
                k3r = vi + half * k2v
                k3v = ui - c * k3r
                k4r = vi + dt * k3v
                k4v = ui - c * k4r
                sixth = fpar[F_SIXTH_DT]
                rn[i, d] = ri + sixth * (k1r + 2.0 * k2r + 2.0 * k3r + k4r)
                vn[i, d] = vi + sixth * (k1v + 2.0 * k2v + 2.0 * k3v + k4v)
        if ipar[I_HAS_SPEED] == 1:
            s = 0.0
            for d in range(dim):
                s += vn[i, d] * vn[i, d]
            speed = math.sqrt(s)
            limit = fpar[F_MAX_SPEED]
            if speed > limit:
                for d in range(dim):
                    vn[i, d] = vn[i, d] / speed * limit
