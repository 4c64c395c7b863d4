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
"""

from __future__ import annotations

import numpy as np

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
    """

    def __init__(self, dynamics, leader_position: np.ndarray, leader_velocity: np.ndarray,
                 dt: float, params=None):
        self.dynamics = dynamics
        self.leader_position = np.asarray(leader_position, dtype=np.float64)
        self.leader_velocity = np.asarray(leader_velocity, dtype=np.float64)
        self.dt = dt
        self.params = dynamics.tunable_values({}, 1) if params is None else dict(params)
        self.source = ""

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

    def derivative(self, rho: np.ndarray, w: np.ndarray,
                   command: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``(d rho / dt, d w / dt)``, each (N, A, D), under the agents' ``command`` (N, A, D)."""
        r, v = self.absolute(rho, w)
        dr_dt, dv_dt = self.dynamics.derivative(r, v, command, self.params_for(len(r)))
        # w + (dr/dt - v) rather than dr/dt - v_vl: exact when positions follow the velocities
        # (no rounding of v_vl + w - v_vl in control.linearize's small steps)
        return w + (dr_dt - v), dv_dt

    def jacobian(self, rho: np.ndarray, w: np.ndarray,
                 command: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``(F_x, F_u)`` of :meth:`derivative` at states (N, A, D): (N, 2n, 2n), (N, 2n, n).

        The dynamics' analytic ``derivative_jacobian`` where it returns
        arrays, central differences of ``derivative`` otherwise (step
        ``eps^(1/3)`` times the largest position, velocity or command in
        play, at least 1).
        """
        r, v = self.absolute(rho, w)
        result = self.dynamics.derivative_jacobian(r, v, command, self.params_for(len(r)))
        self.source = "numeric" if result is None else "analytic"
        if result is None:
            result = self._numeric_jacobian(r, v, command)
        batch, n = rho.shape[0], rho[0].size
        d_state, d_input = (np.asarray(a, dtype=np.float64) for a in result)
        return d_state.reshape(batch, 2 * n, 2 * n), d_input.reshape(batch, 2 * n, n)

    def _numeric_jacobian(self, r, v, u):
        columns = self._central_columns(
            lambda *x: self.dynamics.derivative(*x, self.params_for(len(x[0]))), (r, v, u))
        return np.concatenate(columns[:2], axis=2), columns[2]

    def step_jacobian(self, rho: np.ndarray, w: np.ndarray,
                      command: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """One engine step differentiated: ``(Phi_x, Phi_u)``, (N, 2n, 2n) and (N, 2n, n).

        Central differences of :meth:`~formation.interfaces.Dynamics.step`
        with the command held, at the given state and command (the leader's
        own motion over the step cancels in the relative state).
        """
        r, v = self.absolute(rho, w)
        columns = self._central_columns(
            lambda *x: self.dynamics.step(*x, self.dt, self.params_for(len(x[0]))), (r, v, command))
        return np.concatenate(columns[:2], axis=2), columns[2]

    @staticmethod
    def _central_columns(function, point):
        """Central-difference Jacobian columns of ``function(r, v, u) -> (a, b)`` per argument.

        Returns three arrays (N, 2n, n): the derivatives of ``[a, b]``
        (flattened per candidate) with respect to ``r``, ``v`` and ``u``.
        """
        batch, agents, dim = point[0].shape
        n = agents * dim
        h = CBRT_EPS * max([1.0] + [float(np.max(np.abs(a))) for a in point])
        eye = np.eye(n).reshape(n, agents, dim)
        columns = []
        for which in range(3):
            plus = [np.repeat(a[:, None], n, axis=1) for a in point]
            minus = [a.copy() for a in plus]
            plus[which] = plus[which] + h * eye[None]
            minus[which] = minus[which] - h * eye[None]
            flat = [[a.reshape(-1, agents, dim) for a in group] for group in (plus, minus)]
            (ap, bp), (am, bm) = (function(*group) for group in flat)
            da = (ap - am).reshape(batch, n, n) / (2 * h)
            db = (bp - bm).reshape(batch, n, n) / (2 * h)
            columns.append(np.transpose(np.concatenate([da, db], axis=2), (0, 2, 1)))
        return columns
