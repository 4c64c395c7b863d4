"""The tether term: no force within `length` of the leader, a spring beyond it."""

import numpy as np

from formation.interfaces import ControllerTerm
from formation.params import Param


class Tether(ControllerTerm):
    """Leash to the leader: ``-gain * unit(r_i - r_vl) * max(0, |r_i - r_vl| - length)``.

    Parameters
    ----------
    gain : float, 1/s^2
        Stiffness of the leash once it is taut (gain table, one value per mode).
    length : float, m
        Slack length: no pull closer than this to the leader (tunable).
    """

    params = (
        Param("gain", "1/s^2", "leash stiffness once taut", role="gain", lower=0.0),
        Param("length", "m", "slack length of the leash", 10.0, lower=0.0, role="tunable"),
    )

    def acceleration(self, ctx, params):
        offset = ctx.leader_offset                      # (B, A, D), r_i - r_vl; do not modify
        distance = ctx.leader_distance[..., None]       # (B, A, 1)
        length = params["length"][:, None, None]        # (B,) -> (B, 1, 1)
        gain = params["gain"][:, None, None]
        stretch = np.maximum(distance - length, 0.0)
        unit = offset / np.maximum(distance, 1e-12)     # no division by zero on the leader itself
        return -gain * stretch * unit                   # a new (B, A, D) float64 array
