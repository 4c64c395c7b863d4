"""Kernels of :class:`formation.plugins.limits.NormClip`, on the contract of
:mod:`formation.kernels`: ``data`` = (has an acceleration limit, its value, has a speed
limit, its value)."""

from __future__ import annotations

import math

from formation.kernels import kernel


@kernel
def norm_clip(data, tune, ax, ay, az):
    """The acceleration clip in 2-norm, direction kept; returns (ax, ay, az, clipped)."""
    if data[0] == 0.0:
        return ax, ay, az, False
    limit = data[1]
    s = 0.0
    s += ax * ax
    s += ay * ay
    s += az * az            # 0 in 2-D: adding +0.0 leaves the sum as numpy's
    norm = math.sqrt(s)
    if norm > limit:
        return ax / norm * limit, ay / norm * limit, az / norm * limit, True
    return ax, ay, az, False


@kernel
def speed_clip(data, tune, v_next):
    """Every agent's speed clipped to ``data[3]`` (direction kept) when a limit is set."""
    if data[2] == 0.0:
        return
    limit = data[3]
    n_agents, dim = v_next.shape
    three = dim == 3
    for i in range(n_agents):
        s = 0.0
        s += v_next[i, 0] * v_next[i, 0]
        s += v_next[i, 1] * v_next[i, 1]
        if three:
            s += v_next[i, 2] * v_next[i, 2]
        speed = math.sqrt(s)
        if speed > limit:
            for d in range(dim):
                v_next[i, d] = v_next[i, d] / speed * limit
