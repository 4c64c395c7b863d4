"""Actuation limits."""

from __future__ import annotations

from typing import ClassVar

import numpy as np

from formation.interfaces import Limits
from formation.kernels import LimitsKernels, Packed
from formation.params import Param


class NormClip(Limits):
    """Clip each agent's acceleration to a 2-norm, direction kept; optional speed clip.

    Parameters
    ----------
    max_acceleration : float or None, m/s^2
        Largest acceleration norm (published: 2); ``null`` for none.
    max_speed : float or None, m/s
        Largest speed, enforced after each dynamics step by scaling the
        velocity back onto the limit; ``null`` (the faithful paper model) for
        none.
    """

    params = (
        Param("max_acceleration", "m/s^2", "largest acceleration norm", 2.0, lower=0.0,
              lower_open=True, optional=True),
        Param("max_speed", "m/s", "largest speed (null: unlimited)", None, lower=0.0,
              lower_open=True, optional=True),
    )
    #: configurations formation.testing checks
    conformance_params: ClassVar = [{}, {"max_acceleration": 2.0, "max_speed": 10.0},
                                    {"max_acceleration": None}]

    kernels = LimitsKernels(limit="formation.plugins.limits_kernels:norm_clip",
                            limit_speed="formation.plugins.limits_kernels:speed_clip")

    def kernel_pack(self, layout):
        """(has an acceleration limit, its value, has a speed limit, its value)."""
        acc, speed = self.max_acceleration, self.max_speed
        return Packed([float(acc is not None), 0.0 if acc is None else float(acc),
                       float(speed is not None), 0.0 if speed is None else float(speed)])

    def limit(self, acceleration, velocities):
        if self.max_acceleration is None:
            return acceleration, np.zeros(acceleration.shape[:2], dtype=bool)
        norm = np.sqrt(np.sum(acceleration**2, axis=-1))
        saturated = norm > self.max_acceleration
        scaled = acceleration / np.where(saturated, norm, 1.0)[..., None] * self.max_acceleration
        return np.where(saturated[..., None], scaled, acceleration), saturated

    def limit_speed(self, velocities):
        if self.max_speed is None:
            return velocities
        speed = np.sqrt(np.sum(velocities**2, axis=-1))
        fast = speed > self.max_speed
        scaled = velocities / np.where(fast, speed, 1.0)[..., None] * self.max_speed
        return np.where(fast[..., None], scaled, velocities)
