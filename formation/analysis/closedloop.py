"""The closed loop in the leader's frame, evaluated with the scenario's own term objects.

Every quantity of the analysis (the equilibrium, the Jacobian, the nonlinear
``nlsys``) comes from the terms of ``scenario.model`` called exactly as the
engine calls them: a :class:`~formation.interfaces.StepContext` is built for a
batch of states and each term's :meth:`acceleration` (or its optional
:meth:`jacobian`) is summed. So any plug-in term is analysed without knowing
what it is. The agents move by the scenario's own dynamics plug-in
(:mod:`~formation.analysis.plant`), not by an assumed double integrator.

The state is relative to the virtual leader: offsets ``rho = r - r_vl`` and
velocity offsets ``w = v - v_vl`` of every agent. The leader is frozen at an
*operating point* (:mod:`~formation.analysis.operating`; the names defined
there are re-exported here).
"""

from __future__ import annotations

import numpy as np

from formation.interfaces import Dynamics, StatefulDynamics, StatefulTerm, StepContext
from formation.analysis.operating import (AnalysisError, OperatingPoint, initial_offsets,
                                          leader_time_at_distance, mode_index, operating_point)
from formation.analysis.plant import CBRT_EPS, AnalysisPlant

__all__ = ["AnalysisError", "ClosedLoop", "OperatingPoint", "initial_offsets",
           "leader_time_at_distance", "mode_index", "operating_point"]


def _positive_length_params(term, params) -> list[float]:
    """The term's positive scalar parameters in metres (static and tunable)."""
    out = []
    for p in term.params:
        if p.unit != "m" or p.kind != "float" or p.role == "gain":
            continue
        value = getattr(term, p.name, None)
        if p.name in params:
            value = float(np.min(params[p.name]))
        if isinstance(value, (int, float)) and np.isfinite(value) and value > 0:
            out.append(float(value))
    return out


class ClosedLoop:
    """The scenario's controller for a batch of designs at one operating point.

    Parameters
    ----------
    scenario : Scenario
    design : array_like, shape (n,) or (B, n)
        Raw design vectors.
    point : OperatingPoint

    Raises
    ------
    AnalysisError
        The scenario's dynamics has no continuous-time ``derivative``, or a
        term keeps state (a :class:`~formation.interfaces.StatefulTerm`).
    """

    def __init__(self, scenario, design, point: OperatingPoint):
        self.scenario = scenario
        self.model = scenario.model
        dynamics = self.model.dynamics
        if type(dynamics).derivative in (Dynamics.derivative, StatefulDynamics.derivative):
            raise AnalysisError(f"dynamics {dynamics.display_name()} defines no derivative(): the "
                                f"analysis linearises the continuous-time model its step "
                                f"integrates (see docs/plugins.md)")
        if (isinstance(dynamics, StatefulDynamics)
                and type(dynamics).steady_internal is StatefulDynamics.steady_internal):
            raise AnalysisError(f"dynamics {dynamics.display_name()} defines no "
                                f"steady_internal(): the analysis linearises round the internal "
                                f"state at rest, which it does not know (see docs/plugins.md)")
        for term_id, term in self.model.terms.items():
            if isinstance(term, StatefulTerm):
                raise AnalysisError(f"controller.terms.{term_id}: {term.display_name()} keeps "
                                    f"per-candidate state (integral action); the analysis "
                                    f"linearises memoryless terms only")
        self.design = scenario.design.as_batch(design)
        self.params = scenario.candidate_params(self.design)
        self.point = point
        self.agents = scenario.agents
        self.dim = self.model.initial_positions.shape[-1]
        self.size = self.agents * self.dim
        self.internal_size = 0
        """``K``: the dynamics' internal floats per agent (0 for a point mass)."""
        self.sources: dict[str, str] = {}
        """How each term was differentiated last: ``analytic`` or ``numeric``."""
        self.plant = AnalysisPlant(self.model.dynamics, point.leader_position,
                                   point.leader_velocity, self.model.dt,
                                   self.model.dynamics.tunable_values(
                                       self.params.for_component("dynamics"), self.batch))
        """The scenario's own dynamics in the leader's frame."""
        self.internal_size = self.plant.internal_size(self.dim)
        self._repeat: dict[int, object] = {}

    @property
    def batch(self) -> int:
        return self.design.shape[0]

    # -- contexts ----------------------------------------------------------------
    def params_for(self, copies: int):
        """CandidateParams with every design repeated ``copies`` times (design-major)."""
        if copies not in self._repeat:
            index = np.repeat(np.arange(self.batch), copies)
            self._repeat[copies] = self.params.subset(index)
        return self._repeat[copies]

    def context(self, rho: np.ndarray, w: np.ndarray, obstacles: list | None = None,
                leader_position=None, leader_velocity=None, mode=None, t=None,
                times=None) -> StepContext:
        """A StepContext for relative states ``rho``, ``w`` of shape (N, A, D).

        The leader is the operating point's unless ``leader_position`` /
        ``leader_velocity`` (N, D) are given; obstacles are the operating
        point's unless given, at the operating point's time unless ``t`` is
        given, or ``times`` (N,): row ``k`` at ``times[k]`` (a recorded run;
        moving obstacles are then measured row by row).
        """
        point = self.point
        n = rho.shape[0]
        lr = np.broadcast_to(point.leader_position if leader_position is None else leader_position,
                             (n, self.dim))
        lv = np.broadcast_to(point.leader_velocity if leader_velocity is None else leader_velocity,
                             (n, self.dim))
        positions = lr[:, None, :] + rho
        velocities = lv[:, None, :] + w
        obstacles = point.obstacles if obstacles is None else obstacles
        t = (point.t if times is None else float(times[0])) if t is None else t
        distance, direction, lead, passed, radii = self.measure_obstacles(
            obstacles, positions, np.ascontiguousarray(lr), np.ascontiguousarray(lv), t, times)
        step = int(round(t / self.model.dt))
        ctx = StepContext(step, t, positions, velocities, np.ascontiguousarray(lr),
                          np.ascontiguousarray(lv), distance, direction, radii, lead, passed)
        ctx.mode = np.full(n, point.mode, dtype=np.int64) if mode is None else np.asarray(mode)
        return ctx

    def measure_obstacles(self, obstacles, positions, lr, lv, t, times):
        """The context's obstacle fields for (N, A, D) positions and the leader's (N, D) state:
        distances (N, O, A), directions (N, O, A, D), the leader's nearest core (N,), passage
        (N,), radii (N, O); at ``t``, or row by row at ``times`` (N,)."""
        n, agents, dim = positions.shape
        if not obstacles:
            return (np.zeros((n, 0, agents)), np.zeros((n, 0, agents, dim)), np.full(n, np.inf),
                    np.ones(n, dtype=bool), np.zeros((n, 0)))
        own = [self.obstacle_params(o, n) for o in obstacles]

        def measure(o, points, p):
            return o.measure(points, t, p) if times is None else o.measure_trace(points, times, p)

        def passage(o, p):
            return o.passed(lr, lv, t, p) if times is None else o.passed_trace(lr, lv, times, p)

        measured = [measure(o, positions, p) for o, p in zip(obstacles, own)]
        lead = np.min(np.stack([measure(o, lr[:, None, :], p)[0][:, 0]
                                for o, p in zip(obstacles, own)]), axis=0)
        return (np.stack([m[0] for m in measured], axis=1), np.stack([m[1] for m in measured], axis=1),
                lead, np.all(np.stack([passage(o, p) for o, p in zip(obstacles, own)]), axis=0),
                np.stack([o.radius_of(p, n) for o, p in zip(obstacles, own)], axis=1))

    def obstacle_params(self, obstacle, rows: int) -> dict[str, np.ndarray]:
        """An obstacle's tunables for ``rows`` states (design-major, as :meth:`params_for`);
        the scenario's values for an obstacle that is not the model's."""
        index = next((i for i, o in enumerate(self.model.obstacles) if o is obstacle), None)
        if index is None:
            return obstacle.tunable_values({}, rows)
        table = self.params_for(rows // self.batch).for_component(f"obstacles[{index}]")
        return obstacle.tunable_values(table, rows)

    def term_params(self, params, term_id: str, mode: np.ndarray) -> dict:
        """A term's tunables and its gains of ``mode`` (N,), as the engine passes them."""
        out = dict(params.for_component(f"terms.{term_id}"))
        rows = np.arange(len(mode))
        for gain, table in params.gains.get(term_id, {}).items():
            out[gain] = table[rows, mode]
        return out

    # -- accelerations -----------------------------------------------------------
    def term_accelerations(self, ctx: StepContext, params=None) -> dict[str, np.ndarray]:
        """Each term's contribution (N, A, D) at ``ctx``; ``params`` defaults to one row per design."""
        params = self.params_for(ctx.batch // self.batch) if params is None else params
        return {term_id: term.acceleration(ctx, self.term_params(params, term_id, ctx.mode))
                for term_id, term in self.model.terms.items()}

    def acceleration(self, rho: np.ndarray, w: np.ndarray, limited: bool = False,
                     obstacles: list | None = None) -> np.ndarray:
        """Summed command for states (B, K, A, D) (K states per design), same shape.

        ``limited`` applies the scenario's limits (the command the agents get).
        """
        shape = rho.shape
        flat_r = rho.reshape(-1, self.agents, self.dim)
        flat_w = w.reshape(-1, self.agents, self.dim)
        ctx = self.context(flat_r, flat_w, obstacles=obstacles)
        total = sum(self.term_accelerations(ctx).values())
        if not isinstance(total, np.ndarray):
            total = np.zeros_like(flat_r)
        if limited:
            total, _ = self.model.limits.limit(total, ctx.velocities)
        return total.reshape(shape)

    def _flat(self, array: np.ndarray) -> np.ndarray:
        return array.reshape(-1, self.agents, self.dim)

    def rest_residual(self, rho: np.ndarray) -> np.ndarray:
        """``d w / dt`` of agents at ``rho`` (B, K, A, D) moving with the leader, same shape.

        Under the summed command and the scenario's dynamics; zero at an
        equilibrium. Without drag it is the command itself; with drag the
        agents need a command that holds the leader's speed. The command is
        taken unlimited (so the terms' analytic Jacobians apply); the
        equilibrium search checks afterwards that the limits do not clip it.
        """
        w = np.zeros_like(rho)
        command = self.acceleration(rho, w)
        _, dw_dt = self.plant.derivative(self._flat(rho), self._flat(w), self._flat(command))
        return dw_dt.reshape(rho.shape)

    def rest_drift(self, rho: np.ndarray) -> np.ndarray:
        """``d rho / dt`` of agents at ``rho`` (B, K, A, D) moving with the leader, same shape.

        Zero for dynamics whose positions follow their velocities; the
        equilibrium search assumes it (agents at rest in the leader's frame).
        """
        w = np.zeros_like(rho)
        command = self.acceleration(rho, w)
        drho_dt, _ = self.plant.derivative(self._flat(rho), self._flat(w), self._flat(command))
        return drho_dt.reshape(rho.shape)

    def rest_stiffness(self, rho: np.ndarray, numeric: bool | None = None) -> np.ndarray:
        """d (d rho/dt, d w/dt) / d rho at ``w = 0``, unlimited command: (B, 2n, A*D).

        ``F_r + F_u K_r`` from the dynamics' and the terms' Jacobians at one
        state per design ``rho`` (B, A, D). Its lower half is the Jacobian of
        :meth:`rest_residual`; a symmetry of the formation is a direction it
        maps to zero.
        """
        w = np.zeros_like(rho)
        d_r, _ = self.jacobian(rho, w, numeric=numeric)
        command = self.acceleration(rho[:, None], w[:, None])[:, 0]
        f_x, f_u = self.plant.jacobian(rho, w, command)
        return f_x[:, :, :self.size] + f_u @ d_r

    # -- Jacobians ---------------------------------------------------------------
    def jacobian(self, rho: np.ndarray, w: np.ndarray | None = None,
                 numeric: bool | None = None) -> tuple[np.ndarray, np.ndarray]:
        """d command / d rho and d command / d w at one state per design, each (B, A*D, A*D).

        Each term's analytic :meth:`~formation.interfaces.ControllerTerm.jacobian`
        is used where it returns arrays, central differences otherwise.
        ``numeric=True`` differentiates every term numerically, ``False``
        insists on analytic derivatives (``AnalysisError`` if one is missing).
        The limits are not included (see :meth:`limit_jacobian`).
        """
        w = np.zeros_like(rho) if w is None else w
        ctx = self.context(rho, w)
        params = self.params_for(1)
        d_r = np.zeros((self.batch, self.size, self.size))
        d_v = np.zeros_like(d_r)
        for term_id, term in self.model.terms.items():
            result = None
            if numeric is not True:
                result = term.jacobian(ctx, self.term_params(params, term_id, ctx.mode))
            if result is None:
                if numeric is False:
                    raise AnalysisError(f"term {term_id!r} ({term.display_name()}) has no analytic "
                                        f"jacobian here")
                result = self.numeric_term_jacobian(term_id, rho, w)
                self.sources[term_id] = "numeric"
            else:
                self.sources[term_id] = "analytic"
            jr, jv = (np.asarray(a, dtype=np.float64).reshape(self.batch, self.size, self.size)
                      for a in result)
            d_r += jr
            d_v += jv
        return d_r, d_v

    def length_scale(self, term_id: str, rho: np.ndarray) -> np.ndarray:
        """The shortest length a term is sensitive to at ``rho`` (B, A, D), per design (B,), m.

        The smallest of the agents' spacing, their distances from the leader,
        their clearance to the kept obstacles and the term's own positive
        parameters in metres; 1 m if none is finite.
        """
        term = self.model.terms[term_id]
        ctx = self.context(rho, np.zeros_like(rho))
        params = self.term_params(self.params_for(1), term_id, ctx.mode)
        candidates = [np.min(ctx.distances.reshape(self.batch, -1), axis=1)]
        lead = ctx.leader_distance.reshape(self.batch, -1)
        candidates.append(np.min(np.where(lead > 0, lead, np.inf), axis=1))
        if ctx.obstacle_distance.shape[1]:
            clear = np.abs(ctx.clearance).reshape(self.batch, -1)
            candidates.append(np.min(np.where(clear > 0, clear, np.inf), axis=1))
        for value in _positive_length_params(term, params):
            candidates.append(np.full(self.batch, value))
        scale = np.min(np.stack(candidates), axis=0)
        return np.where(np.isfinite(scale) & (scale > 0), scale, 1.0)

    def numeric_term_jacobian(self, term_id: str, rho: np.ndarray,
                              w: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Central differences of one term, each (B, A*D, A*D).

        Position step ``eps^(1/3)`` times the term's length scale
        (:meth:`length_scale`); velocity step ``eps^(1/3)`` times the
        largest speed in play (at least 1 m/s).
        """
        term = self.model.terms[term_id]
        n, b = self.size, self.batch
        h_r = CBRT_EPS * self.length_scale(term_id, rho)                      # (B,)
        speed = np.max(np.abs(np.concatenate(
            [w.reshape(b, -1), np.broadcast_to(self.point.leader_velocity, (b, self.dim))], axis=1)),
            axis=1)
        h_v = CBRT_EPS * np.maximum(speed, 1.0)
        eye = np.eye(n).reshape(n, self.agents, self.dim)
        out = []
        for which, h in (("r", h_r), ("v", h_v)):
            step = h[:, None, None, None] * eye[None]                        # (B, n, A, D)
            base_r = np.repeat(rho[:, None], 2 * n, axis=1)
            base_w = np.repeat(w[:, None], 2 * n, axis=1)
            target = base_r if which == "r" else base_w
            target[:, :n] += step
            target[:, n:] -= step
            ctx = self.context(base_r.reshape(-1, self.agents, self.dim),
                               base_w.reshape(-1, self.agents, self.dim))
            params = self.params_for(2 * n)
            acc = term.acceleration(ctx, self.term_params(params, term_id, ctx.mode))
            acc = acc.reshape(b, 2 * n, n)
            out.append(np.transpose((acc[:, :n] - acc[:, n:]) / (2.0 * h[:, None, None]), (0, 2, 1)))
        return out[0], out[1]

    def limit_jacobian(self, rho: np.ndarray, w: np.ndarray | None = None) -> np.ndarray:
        """d limited command / d command at the state's command, (B, A*D, A*D) (identity inside the limit)."""
        w = np.zeros_like(rho) if w is None else w
        n, b = self.size, self.batch
        ctx = self.context(rho, w)
        u = sum(self.term_accelerations(ctx).values())
        u = np.zeros_like(rho) if not isinstance(u, np.ndarray) else u
        scale = max(1.0, float(np.max(np.abs(u))))
        h = CBRT_EPS * scale
        eye = np.eye(n).reshape(n, self.agents, self.dim)
        plus = u[:, None] + h * eye[None]
        minus = u[:, None] - h * eye[None]
        vel = np.repeat(ctx.velocities[:, None], n, axis=1).reshape(-1, self.agents, self.dim)
        up, _ = self.model.limits.limit(plus.reshape(-1, self.agents, self.dim), vel)
        down, _ = self.model.limits.limit(minus.reshape(-1, self.agents, self.dim), vel)
        diff = (up - down).reshape(b, n, n) / (2.0 * h)
        return np.transpose(diff, (0, 2, 1))

    # -- state vectors -----------------------------------------------------------
    @property
    def internal_count(self) -> int:
        """``m = A * K``: internal states of all agents (0 for a point mass)."""
        return self.agents * self.internal_size

    def pack(self, rho: np.ndarray, w: np.ndarray, internal: np.ndarray | None = None) -> np.ndarray:
        """State vectors ``[rho (A*D), w (A*D), z (A*K)]`` for (..., A, D) arrays (and (..., A, K)
        internal states; without ``internal``, ``[rho, w]``)."""
        lead = rho.shape[:-2]
        parts = [rho.reshape(*lead, self.size), w.reshape(*lead, self.size)]
        if internal is not None:
            parts.append(np.asarray(internal).reshape(*lead, self.internal_count))
        return np.concatenate(parts, axis=-1)

    def unpack(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``(rho, w)``, each (..., A, D), of state vectors (..., 2n [+ m])."""
        lead = x.shape[:-1]
        return (x[..., :self.size].reshape(*lead, self.agents, self.dim),
                x[..., self.size:2 * self.size].reshape(*lead, self.agents, self.dim))

    def unpack_internal(self, x: np.ndarray) -> np.ndarray:
        """The internal states (..., A, K) of full state vectors (..., 2n + m)."""
        lead = x.shape[:-1]
        return x[..., 2 * self.size:].reshape(*lead, self.agents, self.internal_size)

    def state_names(self, internal: bool = False) -> list[str]:
        """``rho1_x, ..., w1_x, ...`` and, with ``internal``, ``z1_1, ...`` (agent, then index)."""
        axes = "xyz"[:self.dim]
        names = [f"rho{i + 1}_{a}" for i in range(self.agents) for a in axes]
        names += [f"w{i + 1}_{a}" for i in range(self.agents) for a in axes]
        if internal:
            names += [f"z{i + 1}_{k + 1}" for i in range(self.agents)
                      for k in range(self.internal_size)]
        return names

    def input_names(self) -> list[str]:
        axes = "xyz"[:self.dim]
        return [f"u{i + 1}_{a}" for i in range(self.agents) for a in axes]
