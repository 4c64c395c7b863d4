"""Controller terms of the paper's artificial-potential-field controller.

Each returns its signed contribution to every agent's acceleration, shape
(B, A, D). Neighbourhoods are all-to-all, as in the paper, unless an
inter-agent term is given an ``interaction_range``: a pair farther apart than
it contributes exactly zero (to the acceleration, its Jacobian and the ring's
equilibrium), in the numpy methods and the kernels alike. The paper's
command is ``u = k_ria e_ria - k_via e_via - k_rvl e_rvl - k_vvl e_vvl +
k_obs e_obs``; the signs are built into the terms below.
"""

from __future__ import annotations

import math
from typing import ClassVar

import numpy as np

from formation.interfaces import ControllerTerm, column
from formation.kernels import NoKernel, Packed, TermKernels
from formation.kernels.neighbours import CELL_LIST_MIN_AGENTS, cell_list_size, cell_width
from formation.kernels.npmath import is_whole_power, whole_power
from formation.params import Param


_K = "formation.plugins.terms_kernels:"


def _range_param():
    return Param("interaction_range", "m", "pairs farther apart than this do not interact "
                 "(none: every pair)", None, lower=0.0, lower_open=True, optional=True)


def _beyond(ctx, interaction_range):
    """(B, A, A) bool: pairs farther apart than ``interaction_range`` (an agent and itself
    included), or ``None`` without a range."""
    if interaction_range is None:
        return None
    return ctx.squared_distances > interaction_range * interaction_range


def _squared_range(interaction_range) -> float:
    """What the kernels compare squared distances with (``inf``: every pair)."""
    return math.inf if interaction_range is None else interaction_range * interaction_range


def _ring_neighbours(radius, agents: int, interaction_range):
    """``(k, within)`` for the neighbours ``k = 1 .. A - 1`` round a ring of ``radius``:
    ``within`` (..., A - 1) says whose chord ``2 R sin(pi k / A)`` is within range."""
    k = np.arange(1, agents)
    radius = np.asarray(radius, dtype=np.float64)
    if interaction_range is None:
        return k, np.ones(radius.shape + (agents - 1,), dtype=bool)
    chord = 2.0 * radius[..., None] * np.sin(np.pi * k / agents)
    return k, chord <= interaction_range


class _InRange:
    """What the inter-agent terms share: the range, packed for their kernels, which visit
    only the agents of the cells round each agent (:mod:`formation.kernels.neighbours`)
    when there is a range and enough agents."""

    def kernel_pack(self, layout):
        """``(range^2, cell width, fewest agents for a grid)``, ``inf`` without a range (and
        then no scratch)."""
        reach = self.interaction_range
        if reach is None:
            return Packed(data=[math.inf, math.inf, CELL_LIST_MIN_AGENTS])
        return Packed(data=[_squared_range(reach), cell_width(reach), CELL_LIST_MIN_AGENTS],
                      scratch=cell_list_size(layout.agents, layout.dim))


def _assemble(diagonal=None, pairs=None, shape=None):
    """A Jacobian ``(B, A, D, A, D)`` from per-agent blocks and pairwise blocks.

    ``diagonal[b, i]`` (B, A, D, D) is the block d a_i / d x_i, ``pairs[b, i, j]``
    (B, A, A, D, D) the block d a_i / d x_j (its own diagonal added too).
    """
    if pairs is not None:
        out = np.ascontiguousarray(np.transpose(pairs, (0, 1, 3, 2, 4)))
    else:
        batch, agents, dim = shape
        out = np.zeros((batch, agents, dim, agents, dim))
    if diagonal is not None:
        idx = np.arange(out.shape[1])
        out[:, idx, :, idx, :] += np.transpose(diagonal, (1, 0, 2, 3))
    return out


def _identity_blocks(ctx, coefficient):
    """Per-agent blocks ``coefficient * I``, shape (B, A, D, D), for a (B,) or (B, A) coefficient."""
    batch, agents, dim = ctx.positions.shape
    coefficient = np.broadcast_to(np.asarray(coefficient, dtype=np.float64).reshape(batch, -1),
                                  (batch, agents))
    return coefficient[:, :, None, None] * np.eye(dim)


def _pair_jacobian(ctx, pair_blocks, gain):
    """Jacobian of ``gain * sum_j phi(r_i - r_j)`` given ``d phi / d (r_i - r_j)`` (B, A, A, D, D)."""
    pairs = -column(gain)[..., None, None] * pair_blocks
    diagonal = column(gain)[..., None] * np.sum(pair_blocks, axis=2)
    return _assemble(diagonal, pairs)


class InverseDistanceRepulsion(_InRange, ControllerTerm):
    """Inter-agent repulsion ``+gain * sum_j (r_i - r_j) / |r_i - r_j|^2``.

    The ``1/r`` form the paper's published numbers used.

    Parameters
    ----------
    gain : float, m^2/s^2
        Weight (the paper's ``k_ria``).
    interaction_range : float or None, m
        Pairs farther apart do not interact (default: every pair, as in the paper).
    """

    params = (Param("gain", "m^2/s^2", "repulsion weight (k_ria)", role="gain", lower=0.0),
              _range_param())
    #: configurations formation.testing checks (the kit's agents lie a few metres apart)
    conformance_params: ClassVar = [{}, {"interaction_range": 3.0}]

    kernels = TermKernels(accelerate=_K + "inverse_distance", reads=("positions", "scratch"),
                          prepare=_K + "prepare_cells", prepare_reads=("positions", "scratch"))

    def acceleration(self, ctx, params):
        contribution = ctx.relative_positions / ctx.squared_distances[..., None]
        beyond = _beyond(ctx, self.interaction_range)
        if beyond is not None:
            contribution = np.where(beyond[..., None], 0.0, contribution)
        return column(params["gain"]) * np.sum(contribution, axis=2)


    def jacobian(self, ctx, params):
        d = ctx.relative_positions
        d2 = ctx.squared_distances[..., None, None]          # inf on the diagonal: blocks vanish
        outer = d[..., :, None] * d[..., None, :]
        blocks = np.eye(d.shape[-1]) / d2 - 2.0 * outer / d2**2
        beyond = _beyond(ctx, self.interaction_range)
        if beyond is not None:
            blocks = np.where(beyond[..., None, None], 0.0, blocks)
        d_r = _pair_jacobian(ctx, blocks, params["gain"])
        return d_r, np.zeros_like(d_r)

    def ring_acceleration(self, radius, agents, params):
        """Every pair pushes radially by exactly ``1 / (2R)``: ``gain (A - 1) / (2R)``
        (the pairs within range, with one)."""
        if self.interaction_range is None:
            return params["gain"] * (agents - 1) / (2.0 * radius)
        _, within = _ring_neighbours(radius, agents, self.interaction_range)
        return params["gain"] * np.sum(within, axis=-1) / (2.0 * radius)


class UnitVectorRepulsion(_InRange, ControllerTerm):
    """Inter-agent repulsion ``+gain * sum_j unit(r_i - r_j)``: the paper's Eq. 3.

    Parameters
    ----------
    gain : float, m/s^2
        Weight (the paper's ``k_ria``).
    interaction_range : float or None, m
        Pairs farther apart do not interact (default: every pair, as in the paper).
    """

    params = (Param("gain", "m/s^2", "repulsion weight (k_ria)", role="gain", lower=0.0),
              _range_param())
    #: configurations formation.testing checks (the kit's agents lie a few metres apart)
    conformance_params: ClassVar = [{}, {"interaction_range": 3.0}]

    kernels = TermKernels(accelerate=_K + "unit_vector", reads=("positions", "scratch"),
                          prepare=_K + "prepare_cells", prepare_reads=("positions", "scratch"))

    def acceleration(self, ctx, params):
        contribution = ctx.relative_positions / ctx.distances[..., None]
        beyond = _beyond(ctx, self.interaction_range)
        if beyond is not None:
            contribution = np.where(beyond[..., None], 0.0, contribution)
        return column(params["gain"]) * np.sum(contribution, axis=2)


    def jacobian(self, ctx, params):
        d = ctx.relative_positions
        dist = ctx.distances[..., None, None]                # inf on the diagonal: blocks vanish
        outer = d[..., :, None] * d[..., None, :]
        blocks = np.eye(d.shape[-1]) / dist - outer / dist**3
        beyond = _beyond(ctx, self.interaction_range)
        if beyond is not None:
            blocks = np.where(beyond[..., None, None], 0.0, blocks)
        d_r = _pair_jacobian(ctx, blocks, params["gain"])
        return d_r, np.zeros_like(d_r)

    def ring_acceleration(self, radius, agents, params):
        """A neighbour ``phi`` round the ring pushes radially by ``sin(phi / 2)``, whatever ``R``
        (the neighbours within range)."""
        if self.interaction_range is None:
            push = sum(math.sin(math.pi * k / agents) for k in range(1, agents))
            return params["gain"] * push * np.ones_like(radius)
        k, within = _ring_neighbours(radius, agents, self.interaction_range)
        return params["gain"] * np.sum(np.sin(np.pi * k / agents) * within, axis=-1)

class VelocityConsensus(_InRange, ControllerTerm):
    """Inter-agent velocity consensus ``-gain * sum_j (v_i - v_j)``.

    Parameters
    ----------
    gain : float, 1/s
        Weight (the paper's ``k_via``).
    interaction_range : float or None, m
        Pairs farther apart do not interact (default: every pair, as in the paper).
    """

    params = (Param("gain", "1/s", "velocity-consensus weight (k_via)", role="gain", lower=0.0),
              _range_param())
    #: configurations formation.testing checks (the kit's agents lie a few metres apart)
    conformance_params: ClassVar = [{}, {"interaction_range": 3.0}]

    kernels = TermKernels(accelerate=_K + "consensus", reads=("positions", "velocities", "scratch"),
                          prepare=_K + "prepare_cells", prepare_reads=("positions", "scratch"))

    def acceleration(self, ctx, params):
        v = ctx.velocities
        difference = v[:, :, None, :] - v[:, None, :, :]
        beyond = _beyond(ctx, self.interaction_range)
        if beyond is not None:
            difference = np.where(beyond[..., None], 0.0, difference)
        return -column(params["gain"]) * np.sum(difference, axis=2)


    def jacobian(self, ctx, params):
        batch, agents, dim = ctx.positions.shape
        gain = params["gain"]
        beyond = _beyond(ctx, self.interaction_range)
        if beyond is None:
            pairs = np.broadcast_to(column(gain)[..., None, None] * np.eye(dim),
                                    (batch, agents, agents, dim, dim))
            d_v = _assemble(_identity_blocks(ctx, -agents * gain), pairs)
            return np.zeros_like(d_v), d_v
        within = (~beyond).astype(np.float64)                # an agent and itself: beyond
        pairs = (column(gain) * within)[..., None, None] * np.eye(dim)
        neighbours = np.sum(within, axis=2)                  # (B, A)
        d_v = _assemble(_identity_blocks(ctx, -gain[:, None] * neighbours), pairs)
        return np.zeros_like(d_v), d_v

    def ring_acceleration(self, radius, agents, params):
        return np.zeros_like(radius)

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

    kernels = TermKernels(accelerate=_K + "ring_spring", reads=("positions", "leader_position"))

    def kernel_pack(self, layout):
        return Packed([self.ring_radius])

    def acceleration(self, ctx, params):
        distance = ctx.leader_distance[..., None]
        pull = ctx.leader_offset / distance * (distance - self.ring_radius)
        return -column(params["gain"]) * pull


    def jacobian(self, ctx, params):
        offset = ctx.leader_offset
        distance = ctx.leader_distance[..., None, None]
        eye = np.eye(offset.shape[-1])
        outer = offset[..., :, None] * offset[..., None, :] / distance**2
        blocks = -column(params["gain"])[..., None] * (eye - self.ring_radius * (eye - outer) / distance)
        d_r = _assemble(blocks, shape=offset.shape)
        return d_r, np.zeros_like(d_r)

    def ring_acceleration(self, radius, agents, params):
        return -params["gain"] * (radius - self.ring_radius)

class LeaderVelocityMatch(ControllerTerm):
    """Velocity match with the leader: ``-gain * (v_i - v_vl)``.

    Parameters
    ----------
    gain : float, 1/s
        Damping towards the leader's velocity (the paper's ``k_vvl``).
    """

    params = (Param("gain", "1/s", "leader velocity-match weight (k_vvl)", role="gain", lower=0.0),)

    kernels = TermKernels(accelerate=_K + "velocity_match",
                          reads=("velocities", "leader_velocity"))

    def acceleration(self, ctx, params):
        mismatch = ctx.velocities - ctx.leader_velocity[:, None, :]
        return -column(params["gain"]) * mismatch


    def jacobian(self, ctx, params):
        d_v = _assemble(_identity_blocks(ctx, -params["gain"]), shape=ctx.positions.shape)
        return np.zeros_like(d_v), d_v

    def ring_acceleration(self, radius, agents, params):
        return np.zeros_like(radius)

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

    kernels = TermKernels(
        accelerate=_K + "obstacle_push", reads=("scratch", "obstacle_direction"),
        prepare=_K + "obstacle_strengths",
        prepare_reads=("scratch", "obstacle_distance", "obstacle_radius", "power_workspace"))

    def kernel_pack(self, layout):
        """(power, measured from the surface); ``scratch`` holds a step's strengths (A, O)."""
        if self.measure not in ("center", "surface"):
            raise NoKernel(f"measure={self.measure!r}")
        return Packed([self.power, 1.0 if self.measure == "surface" else 0.0,
                       1.0 if is_whole_power(self.power) else 0.0],
                      scratch=layout.agents * layout.obstacles)

    def strength(self, distance: np.ndarray, reach: np.ndarray) -> np.ndarray:
        """``(reach / distance) ** power``, by repeated squaring for a whole power (the same
        products on every machine, and in the kernel), else numpy's ``**``."""
        if is_whole_power(self.power):
            return whole_power(reach / distance, int(self.power))
        return (reach / distance) ** self.power

    def acceleration(self, ctx, params):
        distance = ctx.obstacle_distance
        if self.measure == "surface":
            distance = ctx.clearance
        reach = params["reach"][:, None, None]
        strength = self.strength(distance, reach)
        push = np.sum(ctx.obstacle_direction * strength[..., None], axis=1)
        return column(params["gain"]) * push

    def jacobian(self, ctx, params):
        """Analytic for point cores (circles in 2-D); ``None`` (numerical) for other geometries.

        The direction's derivative ``(I - n n^T) / d`` holds when every agent
        sees the same core point, which is checked; a 3-D cylinder, or a core
        that is not a point, gets ``None``.
        """
        positions = ctx.positions
        batch, agents, dim = positions.shape
        direction, core_distance = ctx.obstacle_direction, ctx.obstacle_distance
        if direction.shape[1] == 0:
            zeros = np.zeros((batch, agents, dim, agents, dim))
            return zeros, zeros.copy()
        cores = positions[:, None] - core_distance[..., None] * direction       # (B, O, A, D)
        scale = max(1.0, float(np.max(np.abs(positions))))
        if dim != 2 or agents < 2 or not np.all(np.abs(cores - cores[:, :, :1]) <= 1e-9 * scale):
            return None
        distance = ctx.clearance if self.measure == "surface" else core_distance
        reach = params["reach"][:, None, None]
        strength = self.strength(distance, reach)                               # (B, O, A)
        eye = np.eye(dim)
        outer = direction[..., :, None] * direction[..., None, :]
        turn = (eye - outer) / core_distance[..., None, None]
        fall = -self.power / distance[..., None, None] * outer
        blocks = np.sum(strength[..., None, None] * (turn + fall), axis=1)        # (B, A, D, D)
        d_r = _assemble(column(params["gain"])[..., None] * blocks, shape=positions.shape)
        return d_r, np.zeros_like(d_r)

    def ring_acceleration(self, radius, agents, params):
        """No obstacle in play, no push."""
        return np.zeros_like(radius)
