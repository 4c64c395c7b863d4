"""Controller terms with per-candidate state (:class:`formation.interfaces.StatefulTerm`).

Each returns its signed contribution to every agent's acceleration, shape
(B, A, D), in the style of :mod:`formation.plugins.terms`, and keeps what it
integrates in its ``state``.
"""

from __future__ import annotations

from typing import ClassVar

import numpy as np

from formation.interfaces import StatefulTerm, column
from formation.kernels import Packed, TermKernels
from formation.params import Param

_K = "formation.plugins.integral_terms_kernels:"


class LeaderRingIntegral(StatefulTerm):
    """Integral action on the ring spacing: ``-gain * unit(r_i - r_vl) * I_i``.

    ``I_i`` is agent ``i``'s integral of its spacing error ``e_i = |r_i -
    r_vl| - ring_radius``, advanced once per control step (``I += e dt``,
    then clamped to ``[-limit, limit]``: anti-windup) before it is used, and
    zero at the start. Beside :class:`~formation.plugins.terms.LeaderRingSpring`
    it removes the steady spacing error the agents' mutual repulsion leaves
    (the spring alone settles them on a ring wider than ``ring_radius``).

    Parameters
    ----------
    gain : float, 1/s^3
        Integral gain (gain table, one value per mode).
    ring_radius : float, m
        Rest distance from the leader the error is measured from.
    limit : float, m s
        Largest magnitude of each agent's integral (tunable); 0 turns the
        term off.
    """

    params = (
        Param("gain", "1/s^3", "integral gain on the ring spacing error", role="gain", lower=0.0),
        Param("ring_radius", "m", "rest distance from the leader", 1.5, lower=0.0),
        Param("limit", "m s", "anti-windup clamp: the largest magnitude of an agent's integral",
              10.0, lower=0.0, role="tunable"),
    )
    #: configurations formation.testing checks (the contexts' rings are about 3 m wide)
    conformance_params: ClassVar = [{}, {"ring_radius": 3.0, "limit": 0.05}]

    kernels = TermKernels(
        accelerate=_K + "ring_integral_push", reads=("state", "positions", "leader_position"),
        prepare=_K + "ring_integral_advance",
        prepare_reads=("state", "dt", "positions", "leader_position"))

    def kernel_pack(self, layout):
        """(ring_radius,); ``state``: each agent's integral (A,)."""
        return Packed([self.ring_radius], state=layout.agents)

    def init_state(self, batch):
        """``integral`` (B, A), zero; sized by the agents of the first step it sees."""
        return {"integral": np.zeros((batch, 0))}

    def acceleration(self, ctx, params, state, dt):
        state["integral"] = self.advance(ctx, params["limit"], state["integral"], dt)
        distance = ctx.leader_distance[..., None]
        push = ctx.leader_offset / distance * state["integral"][..., None]
        return -column(params["gain"]) * push

    def advance(self, ctx, limit: np.ndarray, integral: np.ndarray, dt: float) -> np.ndarray:
        """The integrals after this step: ``clip(I + e dt, -limit, limit)``, (B, A), new."""
        if integral.shape != ctx.leader_distance.shape:     # the first step: none yet
            integral = np.zeros(ctx.leader_distance.shape)
        error = ctx.leader_distance - self.ring_radius
        bound = limit[:, None]
        return np.minimum(np.maximum(integral + error * dt, -bound), bound)
