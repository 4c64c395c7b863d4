"""Olfati-Saber's flocking algorithm with obstacle avoidance, as three controller terms.

R. Olfati-Saber, "Flocking for multi-agent dynamic systems: algorithms and
theory", IEEE Transactions on Automatic Control 51(3), 2006, Algorithm 3:

``u_i = u_i^alpha + u_i^beta + u_i^gamma``

``olfati-saber-alpha`` (α-agents: the flock's own lattice)
    ``c1 * sum_j phi_alpha(||q_j - q_i||_sigma) n_ij + c2 * sum_j a_ij(q) (p_j - p_i)``
``olfati-saber-beta`` (β-agents: obstacles)
    ``c1 * sum_k phi_beta(||qh_ik - q_i||_sigma) nh_ik + c2 * sum_k b_ik(q) (ph_ik - p_i)``
``olfati-saber-gamma`` (the γ-agent: navigational feedback to the virtual leader)
    ``-c1 * sigma_1(q_i - q_r) - c2 * (p_i - p_r)``

with the paper's building blocks (Section II and VII):

- σ-norm ``||z||_sigma = (sqrt(1 + eps ||z||^2) - 1) / eps`` and its gradient
  ``sigma_eps(z) = z / sqrt(1 + eps ||z||^2)``; ``n_ij = sigma_eps(q_j - q_i)``;
- bump function ``rho_h(z)``: 1 on ``[0, h)``, ``(1 + cos(pi (z - h) / (1 - h))) / 2``
  on ``[h, 1]``, 0 beyond;
- action function ``phi(z) = ((a + b) sigma_1(z + c) + (a - b)) / 2`` with
  ``sigma_1(z) = z / sqrt(1 + z^2)``, ``0 < a <= b``, ``c = |a - b| / sqrt(4 a b)``
  (so ``phi(0) = 0``); ``phi_alpha(z) = rho_h(z / r_alpha) phi(z - d_alpha)`` with
  ``r_alpha = ||r||_sigma``, ``d_alpha = ||d||_sigma``;
- adjacency ``a_ij = rho_h(||q_j - q_i||_sigma / r_alpha)`` (in [0, 1], zero
  beyond the interaction range ``r``);
- β-agents: agent ``i``'s projection on obstacle ``k`` (a sphere of centre
  ``y_k``, radius ``R_k``; a circle in 2-D) ``qh_ik = mu q_i + (1 - mu) y_k``
  with ``mu = R_k / ||q_i - y_k||``, that is ``y_k + R_k a_k`` with
  ``a_k = (q_i - y_k) / ||q_i - y_k||``,
  velocity ``ph_ik = mu (I - a_k a_k^T) p_i``;
  ``phi_beta(z) = rho_h(z / d_beta) (sigma_1(z - d_beta) - 1)``,
  ``b_ik = rho_h(||qh_ik - q_i||_sigma / d_beta)``, ``d_beta = ||d'||_sigma``
  (a purely repulsive push that vanishes beyond ``d'`` from the surface).

Units: as in the paper, lengths enter the σ-norm and the action function as
numbers in metres, and ``eps``, ``a``, ``b``, ``h`` are pure numbers (the
σ-norm is not dimensionally homogeneous). The weights then carry the units:
a gradient weight ``c1`` multiplies ``phi n_ij``, which is of the order of a
distance in metres, so it is in 1/s^2; a consensus or damping weight ``c2``
multiplies a velocity, 1/s; the γ pull ``c1 sigma_1(.)`` has magnitude below
``c1``, in m/s^2.

Every β-agent is built from the obstacle plug-in's measurement (core
distance, outward direction, radius), so any obstacle whose core is a point
(the built-in ``circle``, a cylinder in 3-D) is projected exactly as in the
paper. Each term has kernels (:mod:`formation.plugins.olfati_saber_kernels`),
bit-identical to its numpy method, so a flock runs on the compiled backend.
"""

from __future__ import annotations

import math
from typing import ClassVar

import numpy as np

from formation.interfaces import ControllerTerm, column
from formation.kernels import Packed, TermKernels
from formation.params import Param

_K = "formation.plugins.olfati_saber_kernels:"


# -- the paper's building blocks ---------------------------------------------------------

def sigma_norm(z2, eps):
    """σ-norm of vectors whose squared norms are ``z2``: ``(sqrt(1 + eps z2) - 1) / eps``."""
    return (np.sqrt(1.0 + eps * z2) - 1.0) / eps


def bump(z, h):
    """Bump function ``rho_h(z)``: 1 below ``h``, a half cosine down to 0 at 1, 0 beyond."""
    inner = np.clip(z, h, 1.0)  # keeps cos finite where z is inf (an agent and itself)
    smooth = 0.5 * (1.0 + np.cos(np.pi * (inner - h) / (1.0 - h)))
    return np.where(z < h, 1.0, np.where(z <= 1.0, smooth, 0.0))


def sigma_1(z):
    """``z / sqrt(1 + z^2)`` elementwise."""
    return z / np.sqrt(1.0 + z * z)


def action(z, a, b):
    """The uneven sigmoid ``phi(z) = ((a + b) sigma_1(z + c) + (a - b)) / 2``, ``phi(0) = 0``."""
    c = abs(a - b) / math.sqrt(4.0 * a * b)
    return 0.5 * ((a + b) * sigma_1(z + c) + (a - b))


# -- shared declarations ------------------------------------------------------------------

def _eps(default=0.1):
    return Param("epsilon", "-", "σ-norm parameter eps (lengths in metres)", default, lower=0.0,
                 lower_open=True)


def _bump_h(default):
    return Param("bump", "-", "bump function parameter h: full weight below h times the range",
                 default, lower=0.0, upper=0.99, lower_open=True)


class OlfatiSaberAlpha(ControllerTerm):
    """Olfati-Saber α term: ``c1 sum_j phi_alpha n_ij + c2 sum_j a_ij (p_j - p_i)`` (the lattice).

    Agents closer than ``spacing`` repel, farther ones (within ``range_ratio
    * spacing``) attract, through the action function ``phi_alpha``; the
    consensus part matches neighbours' velocities, weighted by the adjacency
    ``a_ij``. Agents beyond the range do not interact.

    Parameters
    ----------
    c1 : float, 1/s^2
        Gradient (lattice) weight ``c1^alpha`` (gain table).
    c2 : float, 1/s
        Velocity-consensus weight ``c2^alpha`` (gain table).
    spacing : float, m
        Desired distance ``d`` between neighbours (tunable).
    range_ratio : float, -
        Interaction range as a multiple of ``spacing``: ``r = kappa d``
        (paper: 1.2).
    epsilon : float, -
        σ-norm parameter (paper: 0.1).
    a, b : float, -
        Action-function shape, ``0 < a <= b`` (paper: 5, 5): ``a`` bounds the
        attraction, ``b`` the repulsion.
    bump : float, -
        Bump parameter ``h`` of ``phi_alpha`` and ``a_ij`` (paper: 0.2).
    """

    params = (
        Param("c1", "1/s^2", "gradient (lattice) weight c1_alpha", role="gain", lower=0.0),
        Param("c2", "1/s", "velocity-consensus weight c2_alpha", role="gain", lower=0.0),
        Param("spacing", "m", "desired distance d between neighbours", 7.0, lower=0.0,
              lower_open=True, role="tunable"),
        Param("range_ratio", "-", "interaction range r / d", 1.2, lower=1.0, lower_open=True),
        _eps(),
        Param("a", "-", "action function: attraction bound a (0 < a <= b)", 5.0, lower=0.0,
              lower_open=True),
        Param("b", "-", "action function: repulsion bound b (b >= a)", 5.0, lower=0.0,
              lower_open=True),
        _bump_h(0.2),
    )
    #: configurations formation.testing checks
    conformance_params: ClassVar = [{}, {"spacing": 3.0, "a": 2.0, "b": 6.0, "bump": 0.5}]

    kernels = TermKernels(accelerate=_K + "alpha", reads=("positions", "velocities"))

    def kernel_pack(self, layout):
        """``(range_ratio, epsilon, a, b, bump)``; ``spacing`` comes as a tunable."""
        return Packed(data=[self.range_ratio, self.epsilon, self.a, self.b, self.bump])

    def validate(self):
        if self.a > self.b:
            raise ValueError(f"a: expected a <= b = {self.b:g}, got {self.a:g}")

    def acceleration(self, ctx, params):
        eps, h = self.epsilon, self.bump
        d2 = ctx.squared_distances                       # (B, A, A), inf on the diagonal
        s = sigma_norm(d2, eps)
        spacing = params["spacing"][:, None, None]
        r_alpha = sigma_norm((self.range_ratio * spacing) ** 2, eps)
        d_alpha = sigma_norm(spacing**2, eps)
        s = np.where(np.isfinite(s), s, r_alpha)         # an agent and itself: weight 0 below
        weight = bump(s / r_alpha, h)                    # a_ij
        phi = weight * action(s - d_alpha, self.a, self.b)
        toward = -ctx.relative_positions                 # q_j - q_i
        n = toward / np.sqrt(1.0 + eps * np.where(np.isfinite(d2), d2, 0.0))[..., None]
        gradient = np.sum(phi[..., None] * n, axis=2)
        v = ctx.velocities
        consensus = np.sum(weight[..., None] * (v[:, None, :, :] - v[:, :, None, :]), axis=2)
        return column(params["c1"]) * gradient + column(params["c2"]) * consensus


class OlfatiSaberBeta(ControllerTerm):
    """Olfati-Saber β term: repulsion and damping from each agent's projection on every obstacle.

    Each obstacle ``k`` seen by agent ``i`` is replaced by a β-agent on its
    surface, the point nearest the agent, moving with the agent's velocity
    tangent to the surface (scaled by ``R_k / ||q_i - y_k||``). Within
    ``distance`` of the surface the β-agent pushes the agent away and damps
    its velocity relative to the β-agent (its motion towards the surface).

    Parameters
    ----------
    c1 : float, 1/s^2
        Repulsion weight ``c1^beta`` (gain table).
    c2 : float, 1/s
        Damping weight ``c2^beta`` (gain table).
    distance : float, m
        Distance ``d'`` from an obstacle's surface within which it acts
        (tunable; paper: 0.6 d).
    epsilon : float, -
        σ-norm parameter (paper: 0.1).
    bump : float, -
        Bump parameter ``h`` of ``phi_beta`` and ``b_ik`` (paper: 0.9).
    """

    params = (
        Param("c1", "1/s^2", "obstacle repulsion weight c1_beta", role="gain", lower=0.0),
        Param("c2", "1/s", "obstacle damping weight c2_beta", role="gain", lower=0.0),
        Param("distance", "m", "distance d' from an obstacle surface within which it acts", 4.2,
              lower=0.0, lower_open=True, role="tunable"),
        _eps(),
        _bump_h(0.9),
    )
    #: configurations formation.testing checks (the kit's circles lie 2 m or more from agents)
    conformance_params: ClassVar = [{"distance": 6.0}, {"distance": 30.0, "bump": 0.5}]
    kernels = TermKernels(accelerate=_K + "beta", reads=("obstacle_distance", "obstacle_direction",
                                                         "obstacle_radius", "velocities"))

    def kernel_pack(self, layout):
        """``(epsilon, bump)``; ``distance`` comes as a tunable."""
        return Packed(data=[self.epsilon, self.bump])

    def acceleration(self, ctx, params):
        eps, h = self.epsilon, self.bump
        core = ctx.obstacle_distance                     # (B, O, A), ||q_i - y_k||
        outward = ctx.obstacle_direction                 # (B, O, A, D), a_k
        gap = ctx.clearance                              # ||q_i - y_k|| - R_k
        to_beta = -gap[..., None] * outward              # qh_ik - q_i
        s = sigma_norm(gap * gap, eps)
        d_beta = sigma_norm(params["distance"] ** 2, eps)[:, None, None]
        weight = bump(s / d_beta, h)                     # b_ik
        phi = weight * (sigma_1(s - d_beta) - 1.0)
        n = to_beta / np.sqrt(1.0 + eps * gap * gap)[..., None]
        push = np.sum(phi[..., None] * n, axis=1)
        v = ctx.velocities[:, None, :, :]                # (B, 1, A, D)
        mu = ctx.obstacle_radius[:, :, None] / core
        normal = np.sum(outward * v, axis=-1, keepdims=True) * outward
        beta_velocity = mu[..., None] * (v - normal)     # ph_ik
        damping = np.sum(weight[..., None] * (beta_velocity - v), axis=1)
        return column(params["c1"]) * push + column(params["c2"]) * damping


class OlfatiSaberGamma(ControllerTerm):
    """Olfati-Saber γ term: feedback to the leader ``-c1 sigma_1(q_i - q_r) - c2 (p_i - p_r)``.

    ``sigma_1(z) = z / sqrt(1 + ||z||^2)`` bounds the pull towards the
    leader (the γ-agent) by ``c1`` however far the agent is; the second part
    matches the leader's velocity.

    Parameters
    ----------
    c1 : float, m/s^2
        Position-feedback weight ``c1^gamma``: the largest pull (gain table).
    c2 : float, 1/s
        Velocity-feedback weight ``c2^gamma`` (gain table).
    """

    params = (
        Param("c1", "m/s^2", "bounded pull towards the leader c1_gamma", role="gain", lower=0.0),
        Param("c2", "1/s", "leader velocity feedback c2_gamma", role="gain", lower=0.0),
    )
    kernels = TermKernels(accelerate=_K + "gamma", reads=("positions", "leader_position",
                                                          "velocities", "leader_velocity"))

    def acceleration(self, ctx, params):
        offset = ctx.leader_offset                       # q_i - q_r
        scale = np.sqrt(1.0 + np.sum(offset * offset, axis=-1, keepdims=True))
        mismatch = ctx.velocities - ctx.leader_velocity[:, None, :]
        return -column(params["c1"]) * (offset / scale) - column(params["c2"]) * mismatch
