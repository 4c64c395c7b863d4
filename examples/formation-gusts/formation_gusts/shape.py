"""How far the formation's shape is from the desired one: a Procrustes distance, streamed.

The paper's settling time looks at velocities only; this metric looks at
positions. It is the root-mean-square distance, in metres, between the
agents' positions relative to the leader and the desired offsets, after the
desired shape is turned by the rotation that fits it best (a proper
rotation: no reflection, no scaling, no translation, since the shape is
measured relative to the leader).
"""

from __future__ import annotations

from typing import ClassVar

import numpy as np

from formation.interfaces import Metric
from formation.params import REQUIRED, Param


def procrustes_distance(offsets: np.ndarray, shape: np.ndarray) -> np.ndarray:
    """Rotation-free RMS distance between relative positions and a desired shape, in m.

    ``e = min over rotations R of sqrt(mean_i |x_i - R s_i|^2)``, with ``x_i``
    agent ``i``'s position minus the leader's and ``s_i`` its desired offset;
    ``R`` is a proper rotation (det +1) about the leader. Closed forms: in
    2-D with ``P = sum_i s_i . x_i`` and ``Q = sum_i s_i x x_i`` (the z
    component of the cross product), ``sum |x - R s|^2`` is smallest at
    ``|x|^2 + |s|^2 - 2 sqrt(P^2 + Q^2)``; in 3-D (Kabsch) the square root is
    replaced by ``sigma_1 + sigma_2 + sign(det H) sigma_3``, the singular
    values of ``H = sum_i s_i x_i^T``.

    Parameters
    ----------
    offsets : ndarray, shape (..., A, D)
        Positions relative to the leader, m.
    shape : ndarray, shape (A, D)
        Desired offsets, m.

    Returns
    -------
    ndarray, shape (...,)
    """
    x = np.ascontiguousarray(offsets)
    s = np.broadcast_to(shape, x.shape)
    total = np.sum(x * x, axis=(-2, -1)) + np.sum(s * s, axis=(-2, -1))
    if x.shape[-1] == 2:
        p = np.sum(s[..., 0] * x[..., 0] + s[..., 1] * x[..., 1], axis=-1)
        q = np.sum(s[..., 0] * x[..., 1] - s[..., 1] * x[..., 0], axis=-1)
        fit = np.sqrt(p * p + q * q)
    else:
        h = np.einsum("...ai,...aj->...ij", s, x)
        singular = np.linalg.svd(h, compute_uv=False)
        sign = np.sign(np.linalg.det(h))
        fit = singular[..., 0] + singular[..., 1] + np.where(sign < 0, -1.0, 1.0) * singular[..., 2]
    squared = np.maximum(total - 2.0 * fit, 0.0) / x.shape[-2]
    return np.sqrt(squared)


class ProcrustesShapeError(Metric):
    """Formation-shape error: rotation-free RMS distance from the desired shape round the leader, in m.

    At each observed step, ``e(t)`` is :func:`procrustes_distance` of the
    agents' positions minus the leader's against ``shape``. The metric is

    ``final`` (``statistic: final``, the default)
        ``e`` at the run's last observed step: when the settling metric has
        stopped a settled run, at the horizon otherwise, at the failure for
        a failed run. With ``hold-band-settling`` the run stops ``hold``
        seconds after the velocity error entered its band, so this is the
        shape the formation settled into.
    ``max-after-passage``
        The largest ``e`` over the steps from ``delay`` seconds after the
        leader has passed every obstacle to the end of the run: how far
        the shape strays while the formation recovers and holds (``nan``
        if the run ended before).

    Parameters
    ----------
    shape : list of list of float, m
        Desired offset of each agent from the leader, in agent order.
    statistic : {"final", "max-after-passage"}
        Which figure of ``e(t)`` the metric reports.
    delay : float, s
        For ``max-after-passage``: how long after the passage the maximum
        starts to be taken.
    """

    result_name = "shape_error"
    unit = "m"
    sense = "min"
    params = (
        Param("shape", "m", "desired offset of each agent from the leader", REQUIRED, kind="vectors"),
        Param("statistic", "-", "final: at the end of the run; max-after-passage: the largest "
              "after the leader has passed the obstacles (plus delay)", "final", kind="str",
              choices=("final", "max-after-passage")),
        Param("delay", "s", "max-after-passage: start of the maximum after the passage", 0.0,
              lower=0.0),
    )
    #: configurations formation.testing checks (four agents, 2-D and 3-D)
    conformance_params: ClassVar = [
        {"shape": [[3.0, 0.0], [-3.0, 0.0], [0.0, 3.0], [0.0, -3.0]]},
        {"shape": [[3.0, 0.0], [-3.0, 0.0], [0.0, 3.0], [0.0, -3.0]],
         "statistic": "max-after-passage", "delay": 1.0},
        {"shape": [[3.0, 0.0, 0.0], [-3.0, 0.0, 0.5], [0.0, 3.0, 0.0], [0.0, -3.0, -0.5]]},
    ]

    def validate(self):
        if len({len(s) for s in self.shape}) != 1 or len(self.shape[0]) not in (2, 3):
            raise ValueError("shape: expected offsets of 2 or 3 components each, all alike")
        self._shape = np.asarray(self.shape, dtype=np.float64)

    def check_dimensions(self, agents, dim):
        if self._shape.shape != (agents, dim):
            raise ValueError(f"shape: expected {agents} offsets (agents.count) of {dim} components "
                             f"(agents.dim), got {len(self.shape)} of {len(self.shape[0])}")

    def init_state(self, batch):
        return {"value": np.full(batch, np.nan), "passage": np.full(batch, np.nan)}

    def update(self, ctx, params, state, dt):
        error = procrustes_distance(ctx.leader_offset, self._shape)
        if self.statistic == "final":
            state["value"][:] = error
            return
        newly = np.isnan(state["passage"]) & ctx.leader_passed
        state["passage"][newly] = ctx.t
        counting = ~np.isnan(state["passage"]) & (ctx.t >= state["passage"] + self.delay - 1e-9)
        state["value"][counting] = np.fmax(state["value"], error)[counting]
