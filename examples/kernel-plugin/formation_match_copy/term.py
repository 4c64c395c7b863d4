"""The term: ``-gain * (v_i - v_vl)``, numpy method and kernel description side by side."""

from __future__ import annotations

import numpy as np

from formation.interfaces import ControllerTerm, column
from formation.kernels import Packed, TermKernels
from formation.params import Param


class MatchCopy(ControllerTerm):
    """Velocity match with the leader, a plug-in copy: ``-gain * (v_i - v_vl)``.

    Bit for bit the built-in ``leader-velocity-match``, on both backends.

    Parameters
    ----------
    gain : float, 1/s
        Damping towards the leader's velocity (the paper's ``k_vvl``).
    """

    params = (Param("gain", "1/s", "leader velocity-match weight (k_vvl)", role="gain", lower=0.0),)

    # The compiled kernel, by import path (imported only when a loop is compiled), and what
    # it reads from the step context after (i, gain, data, tune), in this order.
    kernels = TermKernels(accelerate="formation_match_copy.kernels:velocity_match",
                          reads=("velocities", "leader_velocity"))

    def kernel_pack(self, layout):
        # No static numbers, no per-candidate state or scratch: the gain arrives as the
        # kernel's `gain` argument (the active mode's value), nothing else is needed.
        return Packed()

    def acceleration(self, ctx, params):
        mismatch = ctx.velocities - ctx.leader_velocity[:, None, :]     # (B, A, D), a new array
        return -column(params["gain"]) * mismatch

    def jacobian(self, ctx, params):
        batch, agents, dim = ctx.positions.shape
        d_v = np.zeros((batch, agents, dim, agents, dim))
        for i in range(agents):
            for k in range(dim):
                d_v[:, i, k, i, k] = -params["gain"]
        return np.zeros_like(d_v), d_v

    def ring_acceleration(self, radius, agents, params):
        return np.zeros_like(radius)      # on the ring every agent moves with the leader
