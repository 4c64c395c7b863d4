"""Checks of the groups that see no context: dynamics, limits, obstacles, leaders."""

from __future__ import annotations

import math

import numpy as np

from formation.testing.arrays import slice_tree
from formation.interfaces import StatefulDynamics
from formation.testing.config import AGENTS, BATCH, DT

STATE = ("positions", "velocities", "acceleration")


class MotionChecks:
    """Mixin of :class:`~formation.testing.checker.Checker` for the array-only groups."""

    # -- dynamics ------------------------------------------------------------------------
    def check_dynamics(self, dim, obstacles):
        """``step``: new (B, A, D) arrays, no mutation, batch == alone, rest and coasting."""
        rng = self.rng
        r = rng.normal(0.0, 10.0, (BATCH, AGENTS, dim))
        v = rng.normal(0.0, 5.0, (BATCH, AGENTS, dim))
        u = rng.normal(0.0, 1.5, (BATCH, AGENTS, dim))
        params = self.param_arrays()
        if isinstance(self.instance, StatefulDynamics):
            self._check_stateful_dynamics(r, v, u, params, dim)
            return
        out = self.pure("step", (r, v, u), 2, STATE, tail=(DT, params))
        self._new_state_arrays(out, (r, v, u), dim)
        self._rest_and_coast(r, v, u)
        self.passed("step: shapes, new arrays, rest and coasting")

    def _check_stateful_dynamics(self, r, v, u, params, dim):
        """``step`` with internal state: shapes, new arrays, batch == alone; rest stays rest
        (zero internal state, zero command), and at the steady internal state of a held
        command the internal state does not move."""
        size = self.instance.internal_size(dim)
        if not isinstance(size, (int, np.integer)) or size < 0:
            raise self.fail(f"{self.name}.internal_size({dim}) must be an int >= 0, got {size!r}")
        internal = self.rng.normal(0.0, 1.0, (BATCH, AGENTS, int(size)))
        out = self.pure("step", (r, v, u), 3, STATE, tail=(DT, params, internal))
        self._new_state_arrays(out[:2], (r, v, u), dim)
        self.expect_array(out[2], "step", "internal", (BATCH, AGENTS, int(size)), "(B, A, K)")
        if np.shares_memory(out[2], internal):
            raise self.fail(f"{self.name}.step returned internal sharing memory with its input; "
                            "it must return new arrays")
        own = self.instance.tunable_values({}, BATCH)
        zero = np.zeros_like(u)
        rest = self.call("step", r, np.zeros_like(v), zero, DT, own, np.zeros_like(internal))
        if not (np.array_equal(rest[0], r) and np.array_equal(rest[1], np.zeros_like(v))
                and np.array_equal(rest[2], np.zeros_like(internal))):
            raise self.fail(f"{self.name}.step moved an agent at rest (zero internal state, zero "
                            "command); rest must be an equilibrium")
        steady = self.call("steady_internal", v, u, own)
        self.expect_array(steady, "steady_internal", "output", (BATCH, AGENTS, int(size)), "(B, A, K)")
        held = self.call("derivative", r, v, u, own, steady)
        if not np.allclose(held[2], 0.0, atol=1e-9):
            raise self.fail(f"{self.name}.derivative: the internal state moves at "
                            f"steady_internal() under a held command (max rate "
                            f"{np.max(np.abs(held[2])):g}); it must be the rest of the internal state")
        self.passed("step (stateful): shapes, new arrays, rest; steady_internal is a rest")

    def _new_state_arrays(self, out, args, dim):
        for value, what in zip(out, STATE[:2]):
            self.expect_array(value, "step", what, (BATCH, AGENTS, dim), "(B, A, D)")
            for a, label in zip(args, STATE):
                if np.shares_memory(value, a):
                    raise self.fail(f"{self.name}.step returned {what} sharing memory with its input "
                                    f"{label}; it must return new arrays")

    def _rest_and_coast(self, r, v, u):
        """With the instance's own parameters (``conformance_dissipative`` describes them).

        A model that cannot keep every velocity (a fixed wing: a speed band, no rest)
        defines ``conformance_velocities(velocities)``, the velocities it keeps under zero
        input; rest is then checked only if it keeps rest, and coasting from those."""
        zero = np.zeros_like(u)
        own = self.instance.tunable_values({}, BATCH)
        kept = getattr(self.instance, "conformance_velocities", None)
        if kept is not None:
            v = np.asarray(kept(v), dtype=np.float64)
        if kept is None or np.array_equal(kept(np.zeros_like(v)), np.zeros_like(v)):
            rest_r, rest_v = self.call("step", r, np.zeros_like(v), zero, DT, own)
            if not (np.array_equal(rest_r, r) and np.array_equal(rest_v, np.zeros_like(v))):
                raise self.fail(f"{self.name}.step moved an agent at rest with zero input; rest "
                                "must be an equilibrium")
        if getattr(self.instance, "conformance_dissipative", False):
            return
        _, coast_v = self.call("step", r, v, zero, DT, own)
        if not np.allclose(coast_v, v, rtol=1e-12, atol=1e-12):
            raise self.fail(f"{self.name}.step changed the velocity with zero input (max change "
                            f"{np.max(np.abs(coast_v - v)):g} m/s); zero input must keep velocity "
                            "(a dissipative model sets conformance_dissipative = True)")

    # -- limits ------------------------------------------------------------------------
    def check_limits(self, dim, obstacles):
        """``limit`` only shrinks, keeps unsaturated commands, is idempotent; ``limit_speed`` too."""
        rng = self.rng
        accel = rng.normal(0.0, 1.0, (BATCH, AGENTS, dim)) * \
            rng.choice([1e-3, 0.5, 3.0, 50.0], (BATCH, AGENTS))[..., None]
        accel[0, 0] = 0.0
        velocities = rng.normal(0.0, 8.0, (BATCH, AGENTS, dim))
        limited, saturated = self.pure("limit", (accel, velocities), 2, ("acceleration", "velocities"))
        self.expect_array(limited, "limit", "acceleration", (BATCH, AGENTS, dim), "(B, A, D)")
        self.expect_array(saturated, "limit", "saturated mask", (BATCH, AGENTS), "(B, A)",
                          dtype="bool")
        self._clipping(accel, velocities, limited, saturated)
        self.passed("limit: shapes, clipping")
        speed = self.pure("limit_speed", (velocities,), 1, ("velocities",))
        self.expect_array(speed, "limit_speed", "", (BATCH, AGENTS, dim), "(B, A, D)")
        self._speed_clipping(velocities, speed)
        self.passed("limit_speed: shapes, clipping")

    def _clipping(self, accel, velocities, limited, saturated):
        free = ~saturated
        if not np.array_equal(limited[free], accel[free]):
            raise self.fail(f"{self.name}.limit changed the command of agents it reports as not "
                            "saturated; an unsaturated command must pass unchanged")
        before, after = np.linalg.norm(accel, axis=-1), np.linalg.norm(limited, axis=-1)
        if np.any(after > before * (1.0 + 1e-12)):
            raise self.fail(f"{self.name}.limit increased a command norm ({before.max():g} -> "
                            f"{after.max():g}); a limit may only shrink commands")
        twice, _ = self.call("limit", limited, velocities)
        if not np.allclose(twice, limited, rtol=1e-12, atol=1e-15):
            raise self.fail(f"{self.name}.limit is not idempotent: limiting an already limited "
                            "command changed it further")
        cap = _number(getattr(self.instance, "max_acceleration", None))
        if cap is None:
            return
        if np.any(after > cap * (1.0 + 1e-12)):
            raise self.fail(f"{self.name}.limit returned a command of norm {after.max():g} above "
                            f"max_acceleration = {cap:g}")
        if np.any(saturated != (before > cap)):
            raise self.fail(f"{self.name}.limit saturated mask disagrees with |u| > "
                            f"max_acceleration = {cap:g}")

    def _speed_clipping(self, velocities, speed):
        cap = _number(getattr(self.instance, "max_speed", None))
        norms = np.linalg.norm(speed, axis=-1)
        if cap is not None and np.any(norms > cap * (1.0 + 1e-12)):
            raise self.fail(f"{self.name}.limit_speed returned a speed {norms.max():g} above "
                            f"max_speed = {cap:g}")
        if np.any(norms > np.linalg.norm(velocities, axis=-1) * (1.0 + 1e-12)):
            raise self.fail(f"{self.name}.limit_speed increased a speed; a limit may only shrink")

    # -- obstacles -----------------------------------------------------------------------
    def check_obstacles(self, dim, obstacles):
        """``measure``: (B, N) distances >= 0, (B, N, D) outward unit directions; ``radius_of``
        (B,) finite >= 0; ``passed`` (B,) bool; a geometry that changes with time says so."""
        radius = getattr(self.instance, "radius", None)
        if _number(radius) is None or not math.isfinite(radius) or radius < 0:
            raise self.fail(f"{self.name}.radius must be a finite number >= 0 (the engine reads it), "
                            f"got {radius!r}")
        params = self.param_arrays()
        radii = self._radii(params)
        n = AGENTS + 1
        t = float(self.rng.uniform(0.0, 50.0))
        points = self.rng.normal(0.0, 3.0 * max(float(np.max(radii)), 1.0), (BATCH, n, dim))
        distance, direction = self.pure("measure", (points,), 2, ("positions",), tail=(t, params))
        self.expect_array(distance, "measure", "distance", (BATCH, n), "(B, N)")
        self.expect_array(direction, "measure", "direction", (BATCH, n, dim), "(B, N, D)")
        self._outward(points, distance, direction, radii, t, params)
        self._moves(points, distance, t, params)
        velocity = self.rng.normal(0.0, 5.0, (BATCH, dim))
        passed = self.pure("passed", (points[:, 0, :], velocity), 1, ("position", "velocity"),
                           tail=(t, params))
        self.expect_array(passed, "passed", "", (BATCH,), "(B,)", dtype="bool")
        self.passed("measure, radius_of and passed: shapes, unit directions")

    def _radii(self, params):
        radii = self.call("radius_of", params, BATCH)
        self.expect_array(radii, "radius_of", "", (BATCH,), "(B,)")
        if np.any(radii < 0):
            raise self.fail(f"{self.name}.radius_of returned a negative radius {radii.min():g}")
        for b in range(BATCH):
            alone = self.call("radius_of", slice_tree(params, b), 1)
            self.expect_same(radii[b:b + 1], np.asarray(alone), "radius_of", "output", b)
        return radii

    def _outward(self, points, distance, direction, radii, t, params):
        if np.any(distance < 0):
            raise self.fail(f"{self.name}.measure returned a negative distance {distance.min():g}")
        norms = np.linalg.norm(direction, axis=-1)
        if not np.allclose(norms, 1.0, rtol=0, atol=1e-9):
            worst = norms.flat[np.argmax(np.abs(norms - 1.0))]
            raise self.fail(f"{self.name}.measure returned a direction of norm {worst:g}; directions "
                            "must be unit vectors")
        step = 1e-3 * np.maximum(radii, 1.0)[:, None, None]
        further, _ = self.call("measure", points + step * direction, t, params)
        if np.any(further < distance - 1e-9 * (1.0 + distance)):
            raise self.fail(f"{self.name}.measure direction points towards the core: a step of "
                            f"{float(np.min(step)):g} m along it brought a point closer; it must "
                            "point away")

    def _moves(self, points, distance, t, params):
        """An obstacle that does not declare ``moves`` must measure the same at every time."""
        if getattr(self.instance, "moves", False):
            return
        later, _ = self.call("measure", points, t + 17.0, params)
        if not np.array_equal(later, distance, equal_nan=True):
            raise self.fail(f"{self.name}.measure changes with t but {self.name}.moves is False; "
                            "an obstacle that moves sets moves = True (recorded runs are then "
                            "measured step by step)")

    # -- leaders ---------------------------------------------------------------------------
    def check_leaders(self):
        """``state(t, batch)``: (batch, D), rows equal, batch-size free, velocity = d position / dt."""
        times = [0.0, 0.1, 1.0, 7.3, 55.5, 1000.0] + [float(t) for t in self.rng.uniform(0.0, 200.0, 4)]
        first = self.call("state", 0.0, BATCH)
        if not isinstance(first, tuple) or len(first) != 2:
            raise self.fail(f"{self.name}.state must return (position, velocity), got "
                            f"{type(first).__name__}")
        shape = np.shape(first[0])
        dim = shape[-1] if len(shape) == 2 else None
        if dim not in (2, 3):
            raise self.fail(f"{self.name}.state(0.0, {BATCH}) returned position of shape {shape} but "
                            f"the contract is (batch, D) = ({BATCH}, D) with D = 2 or 3")
        kept = [np.array(a) for a in first]
        for t in times:
            single = self._leader_at(t, dim)
            self._leader_derivative(t, single)
        for before, now, what in zip(kept, first, ("position", "velocity")):
            if not np.array_equal(before, now):
                raise self.fail(f"{self.name}.state returned a {what} array that later calls "
                                "modified; return new (or read-only) arrays")
        self.passed(f"state: shapes, D={dim}, rows equal, derivative")

    def _leader_at(self, t, dim):
        """The state at ``t`` for a batch of one and of B: shapes, equal rows, equal to alone."""
        single = None
        for batch in (1, BATCH):
            position, velocity = self.call("state", t, batch)
            self.expect_array(position, "state", f"position at t={t:g}", (batch, dim), "(batch, D)")
            self.expect_array(velocity, "state", f"velocity at t={t:g}", (batch, dim), "(batch, D)")
            for value, what in ((position, "position"), (velocity, "velocity")):
                if not np.all(value == value[:1]):
                    raise self.fail(f"{self.name}.state({t:g}, {batch}) {what} rows differ; the "
                                    "leader is a function of time only")
            if single is None:
                single = (position.copy(), velocity.copy())
                continue
            for whole, alone, what in zip((position, velocity), single, ("position", "velocity")):
                if not np.array_equal(whole[:1], alone):
                    raise self.fail(f"{self.name}.state({t:g}, {batch}) {what} differs from "
                                    f"state({t:g}, 1)")
        return single

    def _leader_derivative(self, t, single):
        h = 1e-6
        ahead, _ = self.call("state", t + h, 1)
        slope = (ahead - single[0]) / h
        if not np.allclose(slope, single[1], rtol=1e-4, atol=1e-4):
            raise self.fail(f"{self.name}.state velocity {single[1][0].tolist()} at t={t:g} is not "
                            f"the derivative of its position ({slope[0].tolist()} by a forward "
                            f"difference)")


def _number(value):
    """``value`` if it is a real number (not a bool), else ``None``."""
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        return None
    return value
