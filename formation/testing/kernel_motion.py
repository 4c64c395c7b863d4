"""Kernel checks of the groups whose kernels see no step context: dynamics, limits,
obstacles, leaders.

``dynamics``: ``start`` (if any), then ``step`` over :data:`DYNAMICS_STEPS`
consecutive steps, each from the numpy method's state (a stateful model's internal state
carried by both, and compared: the kernel's first ``A * K`` state floats). ``limits``: ``limit``
per agent (command and saturation) and ``limit_speed``, on commands and
velocities scaled so that some are clipped. ``obstacles``: ``measure`` on
:data:`POINTS` random points per candidate at a random time, ``radius``, and
the loop's passage. ``leaders``: ``state`` at random times, on the time
step's grid and off it, past the end of a path.
"""

from __future__ import annotations

import numpy as np

from formation.interfaces import StatefulDynamics
from formation.kernels import Layout
from formation.testing.config import AGENTS, BATCH, DT
from formation.testing.contexts import make_context
from formation.testing.kernel_inputs import _Own, _row

#: consecutive steps of a dynamics check
DYNAMICS_STEPS = 5
#: points measured per candidate by an obstacle check
POINTS = 24


class MotionKernelChecks:
    """Mixin of :class:`~formation.testing.kernel_checker.KernelCheckBase` for the groups that
    see no context."""

    def packed_layouts(self, obstacles, salt):
        """``(dim, packed, rng)`` for every seed and dimension, ``where`` set for each
        (dimensions the component does not pack are skipped); ``obstacles`` in the layout,
        ``salt`` keeps each check's random numbers its own."""
        for seed in self.seeds:
            for dim in self.dims:
                self.where = f"{self.label}, seed={seed}, D={dim}"
                packed = self.pack(Layout(AGENTS, dim, obstacles, DT))
                if packed is None:
                    continue
                yield dim, packed, self.rng(seed, dim, salt)

    # -- dynamics ---------------------------------------------------------------------------
    def check_dynamics(self):
        for dim, packed, rng in self.packed_layouts(0, 2):
            ctx = make_context(rng, dim=dim, obstacles=0, stage="observe")
            r, v = np.array(ctx.positions), np.array(ctx.velocities)
            tunes = self.tunables(rng, per_candidate=True)
            owns = [_Own(packed) for _ in range(BATCH)]
            for b in range(BATCH):
                if "start" in self.functions:
                    self.call("start", packed.data, self.tune(tunes, b), owns[b].state,
                              writes=owns[b].arrays)
            stateful = isinstance(self.component, StatefulDynamics)
            size = self.component.internal_size(dim) if stateful else 0
            internal = np.zeros((BATCH, AGENTS, size))
            for k in range(DYNAMICS_STEPS):
                a = rng.normal(0.0, 1.5, r.shape)
                if stateful:
                    r_np, v_np, internal = self.component.step(r, v, a, DT, tunes, internal)
                else:
                    r_np, v_np = self.component.step(r, v, a, DT, tunes)
                r_k, v_k = np.full_like(r, np.nan), np.full_like(v, np.nan)
                for b in range(BATCH):
                    rn, vn = np.full(r.shape[1:], np.nan), np.full(r.shape[1:], np.nan)
                    self.call("step", packed.data, self.tune(tunes, b), owns[b].state,
                              float(DT), _row(r, b), _row(v, b), _row(a, b), rn, vn,
                              writes=(*owns[b].arrays, rn, vn))
                    r_k[b], v_k[b] = rn, vn
                detail = f" (step {k}, positions)"
                self.compare("step", r_k, r_np, "step()", ("candidate", "agent", "axis"),
                             detail)
                self.compare("step", v_k, v_np, "step()", ("candidate", "agent", "axis"),
                             detail.replace("positions", "velocities"))
                if stateful:  # the first A * K state floats are the internal state, agent-major
                    kept = np.array([owns[b].state[:AGENTS * size] for b in range(BATCH)])
                    self.compare("step", kept.reshape(internal.shape), internal, "step()",
                                 ("candidate", "agent", "component"),
                                 detail.replace("positions", "internal state"))
                r, v = np.array(r_np), np.array(v_np)

    # -- limits --------------------------------------------------------------------------
    def check_limits(self):
        for dim, packed, rng in self.packed_layouts(0, 3):
            ctx = make_context(rng, dim=dim, obstacles=0, stage="observe")
            tunes = self.tunables(rng, per_candidate=False)
            u = ctx.acceleration * rng.uniform(0.1, 4.0, (BATCH, AGENTS, 1))
            u[0, 0] = 0.0
            v = np.array(ctx.velocities) * rng.uniform(0.1, 3.0, (BATCH, AGENTS, 1))
            u_np, sat_np = self.component.limit(u, v)
            u_k = np.full_like(u, np.nan)
            sat_k = np.zeros((BATCH, AGENTS), dtype=bool)
            for b in range(BATCH):
                for i in range(AGENTS):
                    az = float(u[b, i, 2]) if dim == 3 else 0.0
                    out = self.vector("limit", self.call(
                        "limit", packed.data, self.tune(tunes, b), float(u[b, i, 0]),
                        float(u[b, i, 1]), az), 4, "ax, ay, az, saturated")
                    u_k[b, i], sat_k[b, i] = out[:dim], bool(out[3])
            self.compare("limit", u_k, u_np, "limit()", ("candidate", "agent", "axis"),
                         " (command)")
            self.compare("limit", sat_k, sat_np, "limit()", ("candidate", "agent"),
                         " (saturated)")
            v_np = self.component.limit_speed(v)
            v_k = np.full_like(v, np.nan)
            for b in range(BATCH):
                row = _row(v, b)
                self.call("limit_speed", packed.data, self.tune(tunes, b), row, writes=(row,))
                v_k[b] = row
            self.compare("limit_speed", v_k, v_np, "limit_speed()",
                         ("candidate", "agent", "axis"))

    # -- obstacles -------------------------------------------------------------------------
    def check_obstacles(self):
        for dim, packed, rng in self.packed_layouts(1, 4):
            tunes = self.tunables(rng, per_candidate=True)
            radius = [self.call("radius", packed.data, self.tune(tunes, b)) for b in range(BATCH)]
            self.compare("radius", np.array(radius, dtype=np.float64),
                         np.asarray(self.component.radius_of(tunes, BATCH), dtype=np.float64),
                         "radius_of()", ("candidate",))
            scale = np.where(rng.random((BATCH, POINTS, 1)) < 0.5, 10.0, 60.0)
            points = rng.uniform(-1.0, 1.0, (BATCH, POINTS, dim)) * scale
            t = float(rng.uniform(0.0, 100.0))
            distance, direction = self.component.measure(points, t, tunes)
            d_k = np.full((BATCH, POINTS), np.nan)
            dir_k = np.full((BATCH, POINTS, dim), np.nan)
            for b in range(BATCH):
                for n in range(POINTS):
                    z = float(points[b, n, 2]) if dim == 3 else 0.0
                    out = self.vector("measure", self.call(
                        "measure", packed.data, self.tune(tunes, b), t, float(points[b, n, 0]),
                        float(points[b, n, 1]), z), 4, "distance, dx, dy, dz")
                    d_k[b, n], dir_k[b, n] = out[0], out[1:1 + dim]
            detail = f" at t = {t:g} s"
            self.compare("measure", d_k, distance, "measure()", ("candidate", "point"),
                         detail + " (distance)")
            self.compare("measure", dir_k, direction, "measure()",
                         ("candidate", "point", "axis"), detail + " (direction)")
            self.check_passed(packed, tunes, points[:, 0, :], rng, t)

    def check_passed(self, packed, tunes, position, rng, t):
        """The loop's passage (the ``passed`` kernel, else ``measure``'s direction . velocity >
        0) against ``passed``."""
        velocity = rng.normal(0.0, 5.0, position.shape)
        expected = np.asarray(self.component.passed(position, velocity, t, tunes))
        dim = position.shape[1]
        got = np.zeros(BATCH, dtype=bool)
        own = "passed" in self.functions
        for b in range(BATCH):
            z = float(position[b, 2]) if dim == 3 else 0.0
            vz = float(velocity[b, 2]) if dim == 3 else 0.0
            point = (t, float(position[b, 0]), float(position[b, 1]), z)
            if own:
                got[b] = bool(self.call("passed", packed.data, self.tune(tunes, b), *point,
                                        float(velocity[b, 0]), float(velocity[b, 1]), vz))
                continue
            out = self.call("measure", packed.data, self.tune(tunes, b), *point)
            dot = 0.0
            for d in range(dim):
                dot += out[1 + d] * float(velocity[b, d])
            got[b] = dot > 0.0
        rule = "its passed kernel" if own else "measure's direction . velocity > 0"
        self.compare("passed" if own else "measure", got, expected, "passed()", ("candidate",),
                     f" (the loop's passage: {rule})")

    # -- leaders ----------------------------------------------------------------------------
    def check_leaders(self):
        position, _ = self.component.state(0.0, 1)
        dim = int(np.asarray(position).shape[-1])
        for seed in self.seeds:
            self.where = f"{self.label}, seed={seed}, D={dim}"
            packed = self.pack(Layout(AGENTS, dim, 0, DT))
            if packed is None:
                continue
            rng = self.rng(seed, 5)
            grid = np.arange(0, 2000, int(rng.integers(3, 9)))
            times = np.concatenate([[0.0], grid * DT, rng.uniform(0.0, 3000.0, 60)])
            r_np = np.full((len(times), dim), np.nan)
            v_np = np.full((len(times), dim), np.nan)
            r_k, v_k = np.full_like(r_np, np.nan), np.full_like(v_np, np.nan)
            for n, t in enumerate(times):
                r, v = self.component.state(float(t), 1)
                r_np[n], v_np[n] = np.asarray(r)[0], np.asarray(v)[0]
                rk, vk = np.full(dim, np.nan), np.full(dim, np.nan)
                self.call("state", packed.data, float(t), rk, vk, writes=(rk, vk))
                r_k[n], v_k[n] = rk, vk
            detail = f" at t = {', '.join(f'{t:g}' for t in times[:3])}, ... s"
            self.compare("state", r_k, r_np, "state()", ("time number", "axis"),
                         detail + " (position)")
            self.compare("state", v_k, v_np, "state()", ("time number", "axis"),
                         detail + " (velocity)")
