"""Kernels of :class:`formation.plugins.quadrotor.Quadrotor`, on the contract of
:mod:`formation.kernels`.

``data``: dt and g (:meth:`Quadrotor.kernel_pack`); ``tune``: the candidate's
``attitude_frequency``, ``attitude_damping``, ``drag``, ``max_tilt`` and
``max_thrust_ratio`` (declaration order). ``state``: the internal state, ``K = 2 D`` floats
per agent (``state[i K + d]`` the achieved acceleration on axis ``d``, ``state[i K + D + d]``
its rate), then the candidate's 14 update coefficients, their workspace and its 3 thrust
limits, written once by :func:`quadrotor_start` with the very functions
:meth:`Quadrotor.step` calls (:mod:`formation.plugins.quadrotor_lag`, compiled here).
"""

from __future__ import annotations

import math

from formation.kernels import kernel
from formation.plugins import quadrotor_lag as lag

DT, GRAVITY = range(2)
FREQUENCY, DAMPING, DRAG, MAX_TILT, MAX_THRUST = range(5)
#: state floats after the internal state: the coefficients, their workspace, the limits
EXTRA = lag.COEFFICIENTS + lag.WORKSPACE + 3
#: where the limits start after the internal state
LIMITS = lag.COEFFICIENTS + lag.WORKSPACE

fill_update = kernel(lag.fill_update)
thrust_limits = kernel(lag.thrust_limits)
vertical_thrust = kernel(lag.vertical_thrust)


@kernel
def quadrotor_start(data, tune, state):
    """Once per candidate: the update's coefficients after the internal state (their
    workspace after them), then the thrust limits."""
    base = state.shape[0] - EXTRA
    fill_update(state, base, tune[FREQUENCY], tune[DAMPING], tune[DRAG], data[DT])
    limits = base + LIMITS
    tan_tilt, cap, planar = thrust_limits(tune[MAX_TILT], tune[MAX_THRUST], data[GRAVITY])
    state[limits] = tan_tilt
    state[limits + 1] = cap
    state[limits + 2] = planar


@kernel
def quadrotor(data, tune, state, dt, r, v, a, r_next, v_next):
    """Every agent's next position, velocity and internal state with the command ``a`` held
    over ``dt``, as :meth:`Quadrotor.step`."""
    n_agents, dim = r.shape
    size = 2 * dim
    c = state.shape[0] - EXTRA
    limits = c + LIMITS
    tan_tilt, cap, planar = state[limits], state[limits + 1], state[limits + 2]
    gravity = data[GRAVITY]
    for i in range(n_agents):
        ux, uy = a[i, 0], a[i, 1]
        held_z, cap_h = 0.0, planar
        if dim == 3:
            fz, cap_h = vertical_thrust(a[i, 2], gravity, cap, tan_tilt)
            held_z = fz - gravity
        horizontal = math.sqrt(ux * ux + uy * uy)
        if horizontal > cap_h:
            shrink = cap_h / horizontal
            ux, uy = ux * shrink, uy * shrink
        for d in range(dim):
            held = ux if d == 0 else (uy if d == 1 else held_z)
            k = i * size + d
            ad, jd = state[k], state[k + dim]
            rd, vd = r[i, d], v[i, d]
            r_next[i, d] = (rd + state[c] * vd + state[c + 1] * ad + state[c + 2] * jd
                            + state[c + 3] * held)
            v_next[i, d] = (state[c + 4] * vd + state[c + 5] * ad + state[c + 6] * jd
                            + state[c + 7] * held)
            state[k] = state[c + 8] * ad + state[c + 9] * jd + state[c + 10] * held
            state[k + dim] = state[c + 11] * ad + state[c + 12] * jd + state[c + 13] * held
