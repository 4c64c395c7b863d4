"""Controller terms of the paper's artificial-potential-field controller.

Each returns its signed contribution to every agent's acceleration, shape
(B, A, D). Neighbourhoods are all-to-all, as in the paper. The paper's
command is ``u = k_ria e_ria - k_via e_via - k_rvl e_rvl - k_vvl e_vvl +
k_obs e_obs``; the signs are built into the terms below.
"""

from __future__ import annotations

from typing import ClassVar

import numpy as np

from formation.interfaces import ControllerTerm, column
from formation.params import Param


class InverseDistanceRepulsion(ControllerTerm):
    """Inter-agent repulsion ``+gain * sum_j (r_i - r_j) / |r_i - r_j|^2``.

    The ``1/r`` form the paper's published numbers used.

    Parameters
    ----------
    gain : float, m^2/s^2
        Weight (the paper's ``k_ria``).
    """

    params = (Param("gain", "m^2/s^2", "repulsion weight (k_ria)", role="gain", lower=0.0),)

    def acceleration(self, ctx, params):
        push = np.sum(ctx.relative_positions / ctx.squared_distances[..., None], axis=2)
        return column(params["gain"]) * push


class UnitVectorRepulsion(ControllerTerm):
    """Inter-agent repulsion ``+gain * sum_j unit(r_i - r_j)``: the paper's Eq. 3.

    Parameters
    ----------
    gain : float, m/s^2
        Weight (the paper's ``k_ria``).
    """

    params = (Param("gain", "m/s^2", "repulsion weight (k_ria)", role="gain", lower=0.0),)

    def acceleration(self, ctx, params):
        push = np.sum(ctx.relative_positions / ctx.distances[..., None], axis=2)
        return column(params["gain"]) * push


class VelocityConsensus(ControllerTerm):
    """Inter-agent velocity consensus ``-gain * sum_j (v_i - v_j)``.

    Parameters
    ----------
    gain : float, 1/s
        Weight (the paper's ``k_via``).
    """

    params = (Param("gain", "1/s", "velocity-consensus weight (k_via)", role="gain", lower=0.0),)

    def acceleration(self, ctx, params):
        v = ctx.velocities
        spread = np.sum(v[:, :, None, :] - v[:, None, :, :], axis=2)
        return -column(params["gain"]) * spread


class LeaderRingSpring(ControllerTerm):
    """Spring towards a ring around the leader: ``-gain * unit(r_i - r_vl) (|r_i - r_vl| - ring_radius)``.

    Parameters
    ----------
    gain : float, 1/s^2
        Spring stiffness (the paper's ``k_rvl``).
    ring_radius : float, m
        Rest distance from the leader (the paper's ``d0`` = 1.5 m).
    """

    params = (
        Param("gain", "1/s^2", "ring-spring stiffness (k_rvl)", role="gain", lower=0.0),
        Param("ring_radius", "m", "rest distance from the leader (d0)", 1.5, lower=0.0),
    )

    def acceleration(self, ctx, params):
        distance = ctx.leader_distance[..., None]
        pull = ctx.leader_offset / distance * (distance - self.ring_radius)
        return -column(params["gain"]) * pull


class LeaderVelocityMatch(ControllerTerm):
    """Velocity match with the leader: ``-gain * (v_i - v_vl)``.

    Parameters
    ----------
    gain : float, 1/s
        Damping towards the leader's velocity (the paper's ``k_vvl``).
    """

    params = (Param("gain", "1/s", "leader velocity-match weight (k_vvl)", role="gain", lower=0.0),)

    def acceleration(self, ctx, params):
        mismatch = ctx.velocities - ctx.leader_velocity[:, None, :]
        return -column(params["gain"]) * mismatch


class ObstaclePowerRepulsion(ControllerTerm):
    """Obstacle repulsion ``+gain * sum_o unit(r_i - c_o) * (reach / d_io)^power``.

    ``d_io`` is the agent's distance from the obstacle's core (its centre, as
    published) or from its surface (``measure: surface``). Always on while
    its gain is non-zero.

    Parameters
    ----------
    gain : float, m/s^2
        Weight (the paper's ``k_obs``); the push at ``d = reach``.
    reach : float, m
        Distance at which the potential's push equals the gain (published:
        30 m = 1.5 x the obstacle radius).
    power : float, -
        Fall-off exponent (published: 4).
    measure : {"center", "surface"}
        Distance measured from the core (as published) or from the surface.
    """

    params = (
        Param("gain", "m/s^2", "obstacle repulsion weight (k_obs)", role="gain", lower=0.0),
        Param("reach", "m", "distance where the push equals the gain (D)", 30.0, lower=0.0,
              lower_open=True, role="tunable"),
        Param("power", "-", "fall-off exponent (p)", 4.0, lower=0.0),
        Param("measure", "-", "distance from the obstacle's center or its surface", "center",
              kind="str", choices=("center", "surface")),
    )
    #: configurations formation.testing checks
    conformance_params: ClassVar = [{}, {"measure": "surface", "power": 2.0, "reach": 10.0}]

    def acceleration(self, ctx, params):
        distance = ctx.obstacle_distance
        if self.measure == "surface":
            distance = ctx.clearance
        reach = params["reach"][:, None, None]
        strength = (reach / distance) ** self.power
        push = np.sum(ctx.obstacle_direction * strength[..., None], axis=1)
        return column(params["gain"]) * push
