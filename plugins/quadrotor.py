"""A multirotor's translational dynamics: the cascaded-control abstraction."""

from __future__ import annotations

import functools
from typing import ClassVar

import numpy as np

from formation.interfaces import StatefulDynamics, column
from formation.kernels import DynamicsKernels, Packed
from formation.plugins import quadrotor_lag as lag
from formation.params import Param

#: standard gravity, m/s^2
STANDARD_GRAVITY = 9.80665


class Quadrotor(StatefulDynamics):
    """A quadrotor's translation under its own attitude loop: thrust limits and a lag.

    The formation's command ``u`` asks for a thrust per unit mass ``u + g e_z`` (3-D). The
    vehicle grants it within its limits, altitude first: the vertical thrust ``u_z + g``
    clipped to ``[0, T]`` with ``T = max_thrust_ratio g``, then the horizontal part scaled
    down to at most ``min(f_z tan(max_tilt), sqrt(T^2 - f_z^2))`` (the tilt limit and the
    thrust left). In 2-D the plane is horizontal and the altitude held (``f_z = g``). The
    granted acceleration ``c`` (the thrust less gravity) is held over the step.

    The attitude loop makes the achieved acceleration ``a`` follow ``c`` as a second-order
    lag on every axis, ``a'' = w^2 (c - a) - 2 zeta w a'`` (the horizontal axes: the tilt
    response; in 3-D the vertical axis gets the same lag, the collective thrust's), and
    ``v' = a - drag v``, ``r' = v``. The internal state is ``(a, a')``, ``K = 2 D`` floats
    per agent (the achieved acceleration on every axis, then its rate), zero at the start.

    The update is exact for the held ``c``: the exponential of the per-axis linear system
    ``(r, v, a, a', c)``, computed once per candidate (:mod:`formation.plugins.quadrotor_lag`:
    scaling and squaring in plain arithmetic, shared with the kernels so both agree bit for
    bit). So a step of 0.1 s is as accurate as any, and ``attitude_frequency`` to infinity
    gives the double integrator (with drag) back.

    Parameters
    ----------
    attitude_frequency : float, rad/s
        Natural frequency ``w`` of the attitude loop's lag (about 12 rad/s: a tilt step at
        90 % after some 0.16 s with ``zeta = 0.7``).
    attitude_damping : float, -
        Its damping ratio ``zeta``.
    drag : float, 1/s
        Linear (rotor) drag coefficient; 0 for none.
    max_tilt : float, rad
        Largest tilt of the thrust from vertical.
    max_thrust_ratio : float, -
        Thrust-to-weight ratio, ``T / (m g)``, above 1.
    gravity : float, m/s^2
        ``g``.

    All but ``gravity`` are tunable: a robust study may draw them.
    """

    params = (
        Param("attitude_frequency", "rad/s", "natural frequency of the attitude loop's lag",
              12.0, lower=0.0, lower_open=True, upper=1.0e4, role="tunable"),
        Param("attitude_damping", "-", "damping ratio of the attitude loop's lag", 0.7,
              lower=0.0, lower_open=True, upper=10.0, role="tunable"),
        Param("drag", "1/s", "linear rotor drag coefficient (0: none)", 0.0, lower=0.0,
              upper=100.0, role="tunable"),
        Param("max_tilt", "rad", "largest tilt of the thrust from vertical", 0.6, lower=0.0,
              upper=1.5, role="tunable"),
        Param("max_thrust_ratio", "-", "thrust-to-weight ratio (> 1)", 2.0, lower=1.0,
              lower_open=True, upper=100.0, role="tunable"),
        Param("gravity", "m/s^2", "gravitational acceleration", STANDARD_GRAVITY,
              lower=0.0, lower_open=True),
    )
    #: configurations formation.testing checks: the defaults, a tight, slow, draggy
    #: vehicle (the kit's commands hit both limits), a fast overdamped one
    conformance_params: ClassVar = [
        {},
        {"attitude_frequency": 4.0, "attitude_damping": 0.4, "drag": 0.3, "max_tilt": 0.1,
         "max_thrust_ratio": 1.05},
        {"attitude_frequency": 300.0, "attitude_damping": 1.5, "max_tilt": 1.2,
         "max_thrust_ratio": 4.0},
    ]

    kernels = DynamicsKernels(step="formation.plugins.quadrotor_kernels:quadrotor",
                              start="formation.plugins.quadrotor_kernels:quadrotor_start")

    def internal_size(self, dim):
        return 2 * dim

    def kernel_pack(self, layout):
        """(dt, g); ``state``: the internal state (A * 2D), then the candidate's update
        coefficients, their workspace and its thrust limits, written by the ``start`` kernel."""
        extra = lag.COEFFICIENTS + lag.WORKSPACE + 3
        return Packed([float(layout.dt), float(self.gravity)],
                      state=layout.agents * 2 * layout.dim + extra)

    def step(self, positions, velocities, acceleration, dt, params, internal):
        dim = positions.shape[-1]
        c = update_table(params, dt)
        held = self.granted(acceleration, params)
        a, rate = internal[..., :dim], internal[..., dim:]
        r_next = positions + c[0] * velocities + c[1] * a + c[2] * rate + c[3] * held
        v_next = c[4] * velocities + c[5] * a + c[6] * rate + c[7] * held
        a_next = c[8] * a + c[9] * rate + c[10] * held
        rate_next = c[11] * a + c[12] * rate + c[13] * held
        return r_next, v_next, np.concatenate([a_next, rate_next], axis=-1)

    def derivative(self, positions, velocities, acceleration, params, internal):
        """``(v, a - drag v, (a', w^2 (c - a) - 2 zeta w a'))`` with ``c`` the granted command."""
        dim = positions.shape[-1]
        omega = column(np.asarray(params["attitude_frequency"], dtype=np.float64))
        zeta = column(np.asarray(params["attitude_damping"], dtype=np.float64))
        drag = column(np.asarray(params["drag"], dtype=np.float64))
        held = self.granted(acceleration, params)
        a, rate = internal[..., :dim], internal[..., dim:]
        jerk = omega * omega * (held - a) - 2.0 * zeta * omega * rate
        return velocities, a - drag * velocities, np.concatenate([rate, jerk], axis=-1)

    def steady_internal(self, velocities, acceleration, params):
        """Under a held command the lag settles on the granted acceleration, at rate zero."""
        held = self.granted(acceleration, params)
        return np.concatenate([held, np.zeros_like(held)], axis=-1)

    def granted(self, acceleration, params):
        """The acceleration the thrust limits grant each agent's command, (B, A, D).

        Parameters
        ----------
        acceleration : ndarray, shape (B, A, D)
            The formation's command, m/s^2.
        params : mapping of str to ndarray (B,)

        Returns
        -------
        ndarray, shape (B, A, D)
        """
        gravity = float(self.gravity)
        tan_tilt, cap, planar = (column(v)[..., 0] for v in limit_table(params, gravity))
        ux, uy = acceleration[..., 0], acceleration[..., 1]
        out = np.array(acceleration, dtype=np.float64)
        cap_h = np.broadcast_to(planar, ux.shape)
        if acceleration.shape[-1] == 3:
            fz = np.minimum(np.maximum(acceleration[..., 2] + gravity, 0.0), cap)
            cap_h = np.minimum(fz * tan_tilt, np.sqrt(cap * cap - fz * fz))
            out[..., 2] = fz - gravity
        horizontal = np.sqrt(ux * ux + uy * uy)
        over = horizontal > cap_h
        with np.errstate(divide="ignore", invalid="ignore"):   # where not over: unused
            shrink = cap_h / horizontal
            out[..., 0] = np.where(over, ux * shrink, ux)
            out[..., 1] = np.where(over, uy * shrink, uy)
        return out


def update_table(params, dt):
    """The 14 update coefficients of every candidate, each a (B, 1, 1) column (or (1, 1, 1)
    when every candidate has the same).

    Each distinct ``(attitude_frequency, attitude_damping, drag)`` is computed once
    (:func:`formation.plugins.quadrotor_lag.update_coefficients`, cached), as the ``start``
    kernel computes it.

    Parameters
    ----------
    params : mapping of str to ndarray (B,)
    dt : float
        s.

    Returns
    -------
    list of ndarray, each shape (B, 1, 1) or (1, 1, 1)
    """
    rows = _per_candidate(params, ("attitude_frequency", "attitude_damping", "drag"),
                          lambda w, z, c: lag.update_coefficients(w, z, c, float(dt)))
    return [column(rows[:, k]) for k in range(lag.COEFFICIENTS)]


def limit_table(params, gravity):
    """Every candidate's ``(tan(max_tilt), thrust cap, planar horizontal cap)``, (B,) each (or
    (1,) when every candidate has the same), each distinct ``(max_tilt, max_thrust_ratio)``
    computed once with :func:`math.tan` (:func:`formation.plugins.quadrotor_lag.thrust_limits`,
    as the ``start`` kernel does)."""
    rows = _per_candidate(params, ("max_tilt", "max_thrust_ratio"),
                          lambda t, q: _limits(t, q, gravity))
    return rows[:, 0], rows[:, 1], rows[:, 2]


def _per_candidate(params, names, function):
    """``function(*values)`` of every candidate's ``names``, rows of an ndarray (B, n), or
    one row when all candidates share their values (the common case: no design sets them)."""
    keys = np.stack([np.asarray(params[n], dtype=np.float64).reshape(-1) for n in names],
                    axis=-1)
    if np.all(keys == keys[:1]):
        return np.array([function(*keys[0].tolist())], dtype=np.float64)
    values, inverse = np.unique(keys, axis=0, return_inverse=True)
    table = np.array([function(*row) for row in values.tolist()], dtype=np.float64)
    return table[inverse.reshape(-1)]


@functools.lru_cache(maxsize=4096)
def _limits(max_tilt: float, max_thrust_ratio: float, gravity: float) -> tuple:
    return lag.thrust_limits(max_tilt, max_thrust_ratio, gravity)
