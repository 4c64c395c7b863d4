"""Safety filters: the smallest change to the command that keeps the agents safe."""

from __future__ import annotations

from typing import ClassVar

import numpy as np

from formation.interfaces import SafetyFilter
from formation.kernels import FilterKernels, NoKernel, Packed
from formation.params import Param

from . import filter_qp


class CBF(SafetyFilter):
    """Discrete-time control barrier functions for double integrators, held command, acceleration bound.

    For each agent, every obstacle gives the half-plane tangent to its
    surface at the agent's closest point, moved out by ``obstacle_margin``,
    and every other agent the half-plane between the two, ``agent_margin``
    apart. With ``h`` the distance to a half-plane and ``s`` its rate, the
    barrier ``B = h - max(0, -s)^2 / (2 a_b)`` (the distance left once
    braking at ``a_b`` has stopped the approach) must satisfy
    ``B(k+1) >= (1 - gamma) B(k)`` for the sampled system with the command
    held over the step: exactly one linear constraint on the command per
    barrier. The command nearest the nominal one that meets them within a
    polytope inside the 2-norm ball of ``max_acceleration`` is the solution
    of a small QP (an active-set solver); when they cannot all be met the
    pair constraints give way before the obstacle ones (docs/safety.md).

    Parameters
    ----------
    gamma : float, -
        Largest fraction of the barrier lost per step (tunable), in (0, 1].
    obstacle_margin : float, m
        Clearance from each obstacle's surface the filter keeps (tunable).
    agent_margin : float, m
        Distance between agent centres the filter keeps (tunable).
    braking : float, -
        Braking budget per agent as a fraction of the acceleration bound's
        inner radius (tunable): ``a_b = braking * rho``.
    max_acceleration : float or None, m/s^2
        The 2-norm bound on the filtered command; ``null`` (default): the
        limits' ``max_acceleration``.
    sides : int
        Facets of the polygon inscribed in the bound's circle (2-D).
    """

    params = (
        Param("gamma", "-", "largest fraction of the barrier lost per step", 0.2, lower=0.0,
              upper=1.0, lower_open=True, role="tunable"),
        Param("obstacle_margin", "m", "clearance from obstacle surfaces the filter keeps", 1.6,
              lower=0.0, role="tunable"),
        Param("agent_margin", "m", "distance between agent centres the filter keeps", 2.05,
              lower=0.0, role="tunable"),
        Param("braking", "-", "braking budget per agent, fraction of the bound's inner radius",
              0.5, lower=0.0, upper=1.0, lower_open=True, role="tunable"),
        Param("max_acceleration", "m/s^2", "2-norm bound on the filtered command (null: the "
              "limits')", None, lower=0.0, lower_open=True, optional=True),
        Param("sides", "-", "facets of the polygon inside the bound's circle (2-D)", 16, kind="int",
              lower=4, upper=256),
    )
    report_metrics: ClassVar = ("filter-min-barrier", "filter-active-steps",
                                "filter-infeasible-steps", "filter-peak-infeasibility",
                                "filter-mean-change", "filter-peak-change")
    #: configurations formation.testing checks
    conformance_params: ClassVar = [{"max_acceleration": 2.0},
                                    {"max_acceleration": 1.0, "gamma": 1.0, "sides": 8}]
    kernels = FilterKernels(
        apply="formation.plugins.filter_kernels:cbf_apply",
        reads=("dt", "positions", "velocities", "obstacle_distance", "obstacle_direction",
               "obstacle_radius", "scratch"))

    def kernel_pack(self, layout):
        """(facet count, inner radius, bound, the facets); scratch: the rows, the QP's memory and
        the table of pair rows (the layout of :mod:`formation.plugins.filter_kernels`)."""
        from .filter_kernels import scratch_size

        if layout.dim not in (2, 3):
            raise NoKernel(f"{layout.dim}-D agents")
        facets, rho = self.polytope(layout.dim)
        data = np.concatenate([[len(facets), rho, float(self.bound)], np.ravel(facets)])
        return Packed(data, scratch=scratch_size(layout.agents, layout.dim, layout.obstacles,
                                                 len(facets)))

    def validate(self):
        self.bound = self.max_acceleration
        self._facets = {}

    def attach(self, limits, dynamics, dt):
        """Take the limits' ``max_acceleration`` when none is given; check the dynamics is a double integrator."""
        if self.max_acceleration is None:
            bound = getattr(limits, "max_acceleration", None)
            if bound is None or not np.isfinite(bound) or bound <= 0.0:
                raise ValueError("max_acceleration: the limits set no acceleration bound; "
                                 "give the filter one (m/s^2)")
            self.bound = float(bound)
        # the barrier's update r' = r + v dt + u dt^2 / 2, v' = v + u dt must be the dynamics'
        r = np.zeros((1, 1, 3))
        v = np.array([[[1.0, -2.0, 0.5]]])
        u = np.array([[[0.3, 0.7, -1.1]]])
        r1, v1 = dynamics.step(r, v, u, dt, dynamics.tunable_values({}, 1))
        if not (np.allclose(r1, v * dt + u * (dt * dt / 2.0), rtol=1e-9, atol=1e-12)
                and np.allclose(v1, v + u * dt, rtol=1e-9, atol=1e-12)):
            raise ValueError(f"the dynamics {dynamics.display_name()} is not a drag-free double "
                             f"integrator (r' = r + v dt + u dt^2 / 2, v' = v + u dt), which the "
                             f"barrier conditions assume")

    def polytope(self, dim: int):
        """Facet normals (M, D) and inner radius of the acceleration polytope."""
        if self.bound is None:
            raise ValueError("max_acceleration: the filter has no bound (attach() not called)")
        if dim not in self._facets:
            sides = self.sides if dim == 2 else 0
            self._facets[dim] = filter_qp.polytope(dim, float(self.bound), sides)
        return self._facets[dim]

    def _param(self, params, name, batch):
        value = params.get(name)
        return np.full(batch, float(getattr(self, name))) if value is None else value

    def filter(self, ctx, acceleration, params, state, dt):
        batch, agents, dim = acceleration.shape
        facets, rho = self.polytope(dim)
        gamma, obstacle_margin, agent_margin, braking = (
            self._param(params, n, batch) for n in ("gamma", "obstacle_margin", "agent_margin",
                                                    "braking"))
        bound = float(self.bound)
        dt = float(dt)
        brake = braking * rho
        clearance = ctx.clearance                                   # (B, O, A)
        direction = ctx.obstacle_direction                          # (B, O, A, D)
        # step 1 of filter_qp.filter_agent for every agent at once, with build_rows' arithmetic
        untouched, barrier = screen(ctx.positions, ctx.velocities, clearance, direction,
                                    acceleration, dt, gamma, obstacle_margin, agent_margin, brake,
                                    bound)
        out = acceleration.copy()
        infeasibility = np.zeros((batch, agents))
        if untouched.all():
            return out, infeasibility, barrier
        rows = clearance.shape[1] + agents - 1 + len(facets)
        G = np.empty((rows, dim))
        b = np.empty(rows)
        for c, i in zip(*np.nonzero(~untouched)):
            n_obs, n_pairs, _ = filter_qp.build_rows(
                i, ctx.positions[c], ctx.velocities[c], clearance[c, :, i], direction[c, :, i, :],
                dt, float(gamma[c]), float(obstacle_margin[c]), float(agent_margin[c]),
                float(brake[c]), facets, rho, G, b)
            _, infeasibility[c, i] = filter_qp.filter_agent(acceleration[c, i], G, b, n_obs,
                                                            n_pairs, bound, out[c, i])
        return out, infeasibility, barrier


def _dot(a, b):
    """``sum_d a[..., d] * b[..., d]`` in the order of filter_qp's loops (bit for bit)."""
    total = np.zeros(np.broadcast_shapes(a.shape, b.shape)[:-1])
    for d in range(a.shape[-1]):
        total = total + a[..., d] * b[..., d]
    return total


def _braking_barrier(h, s, brake):
    """filter_qp.braking_barrier, elementwise."""
    return np.where(s < 0.0, h - s * s / (2.0 * brake), h)


def _cbf_lower_bound(h, s, dt, brake, gamma):
    """filter_qp.cbf_lower_bound, elementwise (the same operations in the same order)."""
    target = (1.0 - gamma) * _braking_barrier(h, s, brake)
    at_zero_rate = h + 0.5 * s * dt
    rising = 2.0 * (target - h - s * dt) / (dt * dt)
    c = np.maximum(at_zero_rate - target, 0.0)   # the branch below is taken only where it is >= 0
    upper = 0.5 * (brake * dt + np.sqrt(brake * brake * dt * dt + 8.0 * brake * c))
    lower = -2.0 * brake * c / upper
    return np.where(at_zero_rate < target, rising, (lower - s) / dt)


def screen(positions, velocities, clearance, direction, acceleration, dt, gamma, obstacle_margin,
           agent_margin, brake, bound):
    """Which agents' commands the filter leaves untouched (B, A), and the lowest barrier (B,).

    The rows of :func:`filter_qp.build_rows` and the first step of
    :func:`filter_qp.filter_agent`, for every candidate and agent at once,
    with the same floating-point operations in the same order (so the same
    bits: tested), so that only the agents it flags need the per-agent QP.
    """
    batch, agents, dim = positions.shape
    col = (slice(None), None, None)
    # obstacles: rows (B, O, A)
    s = _dot(direction, velocities[:, None, :, :])
    h = clearance - obstacle_margin[col]
    lowest = _braking_barrier(h, s, brake[col])
    obstacle_b = _cbf_lower_bound(h, s, dt, brake[col], gamma[col])
    # pairs: rows (B, A, A), agent i's row for agent j at [:, i, j]
    offset = positions[:, :, None, :] - positions[:, None, :, :]
    squared = _dot(offset, offset)
    distance = np.sqrt(squared)
    with np.errstate(invalid="ignore", divide="ignore"):
        normal = np.where(distance[..., None] > 0.0, offset / distance[..., None], 0.0)
    relative = velocities[:, :, None, :] - velocities[:, None, :, :]
    ps = _dot(normal, relative)
    ph = distance - agent_margin[col]
    pair_brake = 2.0 * brake[col]
    pair_lowest = _braking_barrier(ph, ps, pair_brake)
    pair_b = 0.5 * _cbf_lower_bound(ph, ps, dt, pair_brake, gamma[col])
    others = ~np.eye(agents, dtype=bool)
    # the command, and the command clipped to the bound
    norm = np.sqrt(_dot(acceleration, acceleration))
    with np.errstate(divide="ignore"):
        scale = np.where(norm > bound, bound / norm, 1.0)
    value = _dot(direction, acceleration[:, None, :, :])              # (B, O, A)
    meets = np.all((value >= obstacle_b) & (value * scale[:, None, :] >= obstacle_b), axis=1)
    pair_value = _dot(normal, acceleration[:, :, None, :])            # (B, A, A)
    pair_meets = (pair_value >= pair_b) & (pair_value * scale[:, :, None] >= pair_b)
    meets &= np.all(pair_meets | ~others, axis=2)
    barrier = np.full(batch, np.inf)
    if lowest.shape[1]:
        barrier = np.fmin(barrier, np.fmin.reduce(lowest.reshape(batch, -1), axis=1))
    if agents > 1:
        barrier = np.fmin(barrier, np.fmin.reduce(pair_lowest[:, others], axis=1))
    return meets, barrier
