"""Failure checks: conditions that end a candidate's run as infeasible."""

from __future__ import annotations

import numpy as np

from formation.interfaces import FailureCheck
from formation.kernels import CheckKernels, Packed
from formation.params import Param


class AgentSeparation(FailureCheck):
    """Two agents' centres closer than ``min_distance``.

    Parameters
    ----------
    min_distance : float, m
        Smallest allowed centre distance (published: 2 m, agents of 1 m radius).
    """

    reason = "agent collision"
    params = (Param("min_distance", "m", "smallest allowed distance between agent centres", 2.0,
                    lower=0.0),)

    kernels = CheckKernels(failed="formation.plugins.checks_kernels:separation", reads=("closest_pair_distance",))

    def kernel_pack(self, layout):
        return Packed([self.min_distance])

    def failed(self, ctx):
        return np.min(ctx.distances, axis=(1, 2)) < self.min_distance

    def margin(self, metrics):
        return self.min_distance - metrics["min_agent_distance"]


class ObstacleClearance(FailureCheck):
    """An agent's centre closer than ``min_clearance`` to an obstacle's surface.

    Parameters
    ----------
    min_clearance : float, m
        Smallest allowed distance from the surface (published: 1.5 m, i.e.
        21.5 m from the centre of the 20 m circle).
    """

    reason = "obstacle hit"
    params = (Param("min_clearance", "m", "smallest allowed distance from an obstacle surface", 1.5,
                    lower=0.0),)

    kernels = CheckKernels(failed="formation.plugins.checks_kernels:clearance", reads=("min_clearance", "obstacle_radius"))

    def kernel_pack(self, layout):
        return Packed([self.min_clearance])

    def failed(self, ctx):
        if ctx.clearance.shape[1] == 0:
            return np.zeros(ctx.batch, dtype=bool)
        return np.min(ctx.clearance, axis=(1, 2)) < self.min_clearance

    def margin(self, metrics):
        return self.min_clearance - metrics["min_obstacle_distance"]


class FiniteState(FailureCheck):
    """Any position or velocity is NaN or infinite."""

    reason = "non-finite state"

    kernels = CheckKernels(failed="formation.plugins.checks_kernels:finite", reads=("positions", "velocities"))

    def failed(self, ctx):
        finite = np.isfinite(ctx.positions).all(axis=(1, 2)) & np.isfinite(ctx.velocities).all(axis=(1, 2))
        return ~finite
