"""The scenario's own dynamics in the leader's frame, continuous and sampled.

The analysis never assumes a motion model: it calls the scenario's
:class:`~formation.interfaces.Dynamics` plug-in. In continuous time through
:meth:`~formation.interfaces.Dynamics.derivative` (and its optional
:meth:`~formation.interfaces.Dynamics.derivative_jacobian`, central
differences otherwise); sampled through
:meth:`~formation.interfaces.Dynamics.step` itself, the discretisation the
engine runs (zoh or rk4, with drag or a third party's model).

The leader is frozen at the operating point and moves at constant velocity,
so with ``r = r_vl + rho`` and ``v = v_vl + w`` the relative dynamics are
``d rho / dt = dr/dt - v_vl``, ``d w / dt = dv/dt``, and their Jacobians with
respect to ``(rho, w)`` are those of the dynamics with respect to ``(r, v)``.

A :class:`~formation.interfaces.StatefulDynamics` (an actuator lag, an
attitude loop) has an internal state ``z`` (A, K) per agent. The plant then
has two faces: *at rest* (:meth:`AnalysisPlant.derivative`,
:meth:`AnalysisPlant.jacobian`) the internal state is the dynamics'
``steady_internal`` under the held command, which is what the equilibrium
search needs (the formation at rest, ``z`` caught up); *in full*
(:meth:`AnalysisPlant.full_derivative`, :meth:`AnalysisPlant.full_jacobian`,
:meth:`AnalysisPlant.full_step_jacobian`) ``z`` is a state of its own, and
the linearisation's state is ``x = [rho, w, z]``. For a point-mass plug-in
both faces are the same and ``z`` is empty (K = 0).
"""

from __future__ import annotations

import numpy as np

from formation.interfaces import StatefulDynamics

CBRT_EPS = float(np.finfo(float).eps) ** (1.0 / 3.0)
"""Relative central-difference step: balances truncation (h^2) and rounding (eps / h)."""


class AnalysisPlant:
    """The agents' dynamics round one operating point, for relative states (N, A, D).

    Parameters
    ----------
    dynamics : Dynamics
    leader_position, leader_velocity : ndarray, shape (D,)
    dt : float
        The engine's step, s.
    params : mapping of str to ndarray (B,), optional
        The dynamics' tunables, one row per design (a design may set the
        drag); states come design-major, ``N = B * K`` (the scenario's values
        when omitted).

    Attributes
    ----------
    source : str
        How :meth:`jacobian` differentiated last: ``analytic`` or ``numeric``.
    stateful : bool
        The dynamics keeps an internal state (a :class:`~formation.interfaces.StatefulDynamics`).
    """

    def __init__(self, dynamics, leader_position: np.ndarray, leader_velocity: np.ndarray,
                 dt: float, params=None):
        self.dynamics = dynamics
        self.leader_position = np.asarray(leader_position, dtype=np.float64)
        self.leader_velocity = np.asarray(leader_velocity, dtype=np.float64)
        self.dt = dt
        self.params = dynamics.tunable_values({}, 1) if params is None else dict(params)
        self.source = ""
        self.stateful = isinstance(dynamics, StatefulDynamics)

    def internal_size(self, dim: int) -> int:
        """``K``: the dynamics' internal floats per agent in ``dim`` dimensions (0: none)."""
        return int(self.dynamics.internal_size(dim)) if self.stateful else 0

    def params_for(self, rows: int) -> dict[str, np.ndarray]:
        """The dynamics' tunables for ``rows`` states, each design's repeated (design-major)."""
        out = {}
        for name, values in self.params.items():
            values = np.asarray(values, dtype=np.float64).reshape(-1)
            copies, extra = divmod(rows, len(values))
            if extra:
                raise ValueError(f"{rows} states for {len(values)} designs: expected a multiple")
            out[name] = np.repeat(values, copies)
        return out

    def absolute(self, rho: np.ndarray, w: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Positions and velocities (N, A, D) of relative states (N, A, D)."""
        return self.leader_position + rho, self.leader_velocity + w

    # -- at rest (the internal state caught up with the command) -----------------
    def rest_internal(self, rho: np.ndarray, w: np.ndarray, command: np.ndarray) -> np.ndarray:
        """The internal state at rest under ``command`` (N, A, D): (N, A, K); (N, A, 0) without."""
        if not self.stateful:
            return np.zeros(rho.shape[:2] + (0,))
        _, v = self.absolute(rho, w)
        return self._rest_internal_absolute(v, command)

    def _rest_internal_absolute(self, v, u):
        batch, agents, dim = v.shape
        internal = np.asarray(self.dynamics.steady_internal(v, u, self.params_for(len(v))),
                              dtype=np.float64)
        return internal.reshape(batch, agents, self.internal_size(dim))

    def rest_internal_jacobian(self, rho: np.ndarray, w: np.ndarray,
                               command: np.ndarray) -> np.ndarray:
        """``d z* / d command`` of :meth:`rest_internal`, (N, A*K, A*D) (central differences)."""
        if not self.stateful:
            return np.zeros((rho.shape[0], 0, rho[0].size))
        _, v = self.absolute(rho, w)
        columns = self._central_columns(lambda v, u: (self._rest_internal_absolute(v, u),),
                                        (v, command))
        return columns[1]

    def derivative(self, rho: np.ndarray, w: np.ndarray,
                   command: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``(d rho / dt, d w / dt)``, each (N, A, D), under the agents' ``command`` (N, A, D).

        For stateful dynamics, with the internal state at rest under the command
        (:meth:`rest_internal`): what the equilibrium search balances.
        """
        r, v = self.absolute(rho, w)
        dr_dt, dv_dt = self._rest_derivative(r, v, command)
        # w + (dr/dt - v) rather than dr/dt - v_vl: exact when positions follow the velocities
        # (no rounding of v_vl + w - v_vl in control.linearize's small steps)
        return w + (dr_dt - v), dv_dt

    def _rest_derivative(self, r, v, u):
        params = self.params_for(len(r))
        if not self.stateful:
            return self.dynamics.derivative(r, v, u, params)
        dr_dt, dv_dt, _ = self.dynamics.derivative(r, v, u, params,
                                                   self._rest_internal_absolute(v, u))
        return dr_dt, dv_dt

    def jacobian(self, rho: np.ndarray, w: np.ndarray,
                 command: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``(F_x, F_u)`` of :meth:`derivative` at states (N, A, D): (N, 2n, 2n), (N, 2n, n).

        The dynamics' analytic ``derivative_jacobian`` where it returns
        arrays, central differences of ``derivative`` otherwise (step
        ``eps^(1/3)`` times the largest position, velocity or command in
        play, at least 1). Stateful dynamics: central differences of the
        derivative at rest (the internal state following the command).
        """
        r, v = self.absolute(rho, w)
        result = None
        if not self.stateful:
            result = self.dynamics.derivative_jacobian(r, v, command, self.params_for(len(r)))
        self.source = "numeric" if result is None else "analytic"
        if result is None:
            result = self._numeric_jacobian(r, v, command)
        batch, n = rho.shape[0], rho[0].size
        d_state, d_input = (np.asarray(a, dtype=np.float64) for a in result)
        return d_state.reshape(batch, 2 * n, 2 * n), d_input.reshape(batch, 2 * n, n)

    def _numeric_jacobian(self, r, v, u):
        columns = self._central_columns(self._rest_derivative, (r, v, u))
        return np.concatenate(columns[:2], axis=2), columns[2]

    def step_jacobian(self, rho: np.ndarray, w: np.ndarray,
                      command: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """One engine step differentiated: ``(Phi_x, Phi_u)``, (N, 2n, 2n) and (N, 2n, n).

        Central differences of :meth:`~formation.interfaces.Dynamics.step`
        with the command held, at the given state and command (the leader's
        own motion over the step cancels in the relative state). Point-mass
        dynamics only (see :meth:`full_step_jacobian`).
        """
        r, v = self.absolute(rho, w)
        columns = self._central_columns(
            lambda *x: self.dynamics.step(*x, self.dt, self.params_for(len(x[0]))), (r, v, command))
        return np.concatenate(columns[:2], axis=2), columns[2]

    # -- in full: the internal state a state of its own ------------------------------
    def full_derivative(self, rho: np.ndarray, w: np.ndarray, internal: np.ndarray,
                        command: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(d rho / dt, d w / dt, d z / dt)``: (N, A, D), (N, A, D), (N, A, K).

        ``internal`` (N, A, K) is the dynamics' internal state (K = 0 for a
        point mass, whose ``d z / dt`` is then empty).
        """
        if not self.stateful:
            drho_dt, dw_dt = self.derivative(rho, w, command)
            return drho_dt, dw_dt, np.zeros(rho.shape[:2] + (0,))
        r, v = self.absolute(rho, w)
        dr_dt, dv_dt, dz_dt = self.dynamics.derivative(r, v, command, self.params_for(len(r)),
                                                       internal)
        return w + (dr_dt - v), dv_dt, np.asarray(dz_dt, dtype=np.float64).reshape(internal.shape)

    def full_jacobian(self, rho: np.ndarray, w: np.ndarray, internal: np.ndarray,
                      command: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``(F_x, F_u)`` of :meth:`full_derivative`: (N, 2n + m, 2n + m), (N, 2n + m, n).

        ``m = A * K``; the state is ``x = [rho, w, z]`` (each flattened
        agent-major). A point mass gets :meth:`jacobian` (``m = 0``); stateful
        dynamics central differences over ``r``, ``v``, ``z`` and the command.
        """
        if not self.stateful:
            return self.jacobian(rho, w, command)
        r, v = self.absolute(rho, w)
        self.source = "numeric"

        def rhs(r, v, z, u):
            return self.dynamics.derivative(r, v, u, self.params_for(len(r)), z)

        columns = self._central_columns(rhs, (r, v, internal, command))
        return np.concatenate(columns[:3], axis=2), columns[3]

    def full_step_jacobian(self, rho: np.ndarray, w: np.ndarray, internal: np.ndarray,
                           command: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """One engine step of :meth:`full_derivative`'s state differentiated: ``(Phi_x, Phi_u)``,
        (N, 2n + m, 2n + m) and (N, 2n + m, n); central differences of the dynamics' own
        ``step`` over ``r``, ``v``, ``z`` and the held command (:meth:`step_jacobian` for a
        point mass)."""
        if not self.stateful:
            return self.step_jacobian(rho, w, command)
        r, v = self.absolute(rho, w)

        def step(r, v, z, u):
            return self.dynamics.step(r, v, u, self.dt, self.params_for(len(r)), z)

        columns = self._central_columns(step, (r, v, internal, command))
        return np.concatenate(columns[:3], axis=2), columns[3]

    @staticmethod
    def _central_columns(function, point):
        """Central-difference Jacobian columns of ``function(*point) -> outputs``, per argument.

        Parameters
        ----------
        function : callable
            Maps arrays (N, A, k_i) to a tuple of arrays (N, A, j_l).
        point : sequence of ndarray, shape (N, A, k_i)

        Returns
        -------
        list of ndarray, shape (N, A * sum(j_l), A * k_i)
            The derivatives of the outputs (each flattened per candidate, concatenated) with
            respect to each argument; the step is ``eps^(1/3)`` times the largest entry in
            play (at least 1).
        """
        batch, agents = point[0].shape[:2]
        h = CBRT_EPS * max([1.0] + [float(np.max(np.abs(a))) for a in point if a.size])
        columns = []
        for which, arg in enumerate(point):
            width = arg.shape[2]
            k = agents * width
            eye = np.eye(k).reshape(k, agents, width)
            plus = [np.repeat(a[:, None], k, axis=1) for a in point]
            minus = [a.copy() for a in plus]
            plus[which] = plus[which] + h * eye[None]
            minus[which] = minus[which] - h * eye[None]
            flat = [[a.reshape((-1,) + a.shape[2:]) for a in group] for group in (plus, minus)]
            outputs_plus, outputs_minus = (function(*group) for group in flat)
            parts = [(np.asarray(ap) - np.asarray(am)).reshape(batch, k, -1) / (2 * h)
                     for ap, am in zip(outputs_plus, outputs_minus)]
            columns.append(np.transpose(np.concatenate(parts, axis=2), (0, 2, 1)))
        return columns


def replay_internal(dynamics, positions: np.ndarray, velocities: np.ndarray,
                    commands: np.ndarray, dt: float, params, steps: int) -> np.ndarray:
    """The internal state of a recorded run after ``steps`` steps, (A, K).

    The engine starts the internal state at zero and steps it with the command
    of each recorded step; the trace keeps the states and the commands, so
    stepping the dynamics over them again gives the same internal state.

    Parameters
    ----------
    dynamics : StatefulDynamics
    positions, velocities, commands : ndarray, shape (T, A, D)
        One candidate's recorded steps: the state at each step and the command held over it.
    dt : float
    params : mapping of str to ndarray (1,)
        The candidate's dynamics tunables.
    steps : int
        How many recorded steps to replay (``steps <= T``).
    """
    _, agents, dim = positions.shape
    internal = np.zeros((1, agents, int(dynamics.internal_size(dim))))
    for k in range(steps):
        _, _, internal = dynamics.step(positions[k:k + 1], velocities[k:k + 1], commands[k:k + 1],
                                       dt, params, internal)
    return internal[0]
