"""The quadrotor model's exact held-command update and thrust limits, in plain float arithmetic.

Shared, source and all, by :class:`formation.plugins.quadrotor.Quadrotor` (called from
Python) and its kernels (:mod:`formation.plugins.quadrotor_kernels` compiles these very
functions with numba), so both sides run the same float operations in the same order and
agree bit for bit. Nothing here imports numba.

Per axis the state is ``(r, v, a, j)``: position, velocity, achieved acceleration and its
rate, driven by the limited command ``c`` held over the step::

    r' = v,   v' = a - drag v,   a' = j,   j' = w^2 (c - a) - 2 zeta w j

The update is ``x+ = exp(M dt) x`` for the augmented state ``(r, v, a, j, c)`` (``c' = 0``),
exact for the held command up to rounding: :func:`fill_update` computes the
matrix exponential by scaling and squaring (a Taylor series of the matrix halved until its
row-sum norm is at most 1/2, then squared back), using only ``+``, ``*`` and ``/``.
"""

from __future__ import annotations

import functools
import math

#: the augmented state's size: r, v, a, j and the held command
ORDER = 5
#: floats of an ORDER x ORDER matrix
CELLS = ORDER * ORDER
#: workspace :func:`exponential_in_place` uses: the matrix, the sum, a term, a product
WORKSPACE = 4 * CELLS
#: Taylor terms after scaling to norm <= 1/2 (the remainder is below 1e-23)
TERMS = 18
#: the update's coefficients, row by row: r (v, a, j, c), v (v, a, j, c), a (a, j, c), j (a, j, c)
COEFFICIENTS = 14
#: (row, column) of each coefficient in exp(M dt)
COEFFICIENT_CELLS = ((0, 1), (0, 2), (0, 3), (0, 4), (1, 1), (1, 2), (1, 3), (1, 4),
                     (2, 2), (2, 3), (2, 4), (3, 2), (3, 3), (3, 4))


def fill_update(w, at, omega, zeta, drag, dt):
    """Write the update's :data:`COEFFICIENTS` of one candidate to ``w[at:at + 14]``, using
    the :data:`WORKSPACE` floats after them.

    The matrix ``M dt`` of the balanced state ``(r, v, a, j / w, c)`` (its entries of order
    ``w dt``, not ``w^2 dt``, which keeps the exponential accurate for a fast loop) goes to
    the workspace, is halved until its row-sum norm is at most
    1/2 (``s`` times), summed as a Taylor series of :data:`TERMS` terms and squared ``s``
    times. One self-contained function (it calls no other of this module), so that numba
    compiles it as it stands.

    Parameters
    ----------
    w : list of float or ndarray, shape (at + 14 + WORKSPACE,)
    at : int
    omega, zeta, drag : float
        The attitude loop's natural frequency (rad/s) and damping (-), the linear drag (1/s).
    dt : float
        The step, s.
    """
    m = at + COEFFICIENTS
    e, t, p = m + CELLS, m + 2 * CELLS, m + 3 * CELLS
    for k in range(CELLS):
        w[m + k] = 0.0
    wdt = omega * dt                 # in the balanced state (r, v, a, j / w, c)
    w[m + 0 * ORDER + 1] = dt
    w[m + 1 * ORDER + 1] = -drag * dt
    w[m + 1 * ORDER + 2] = dt
    w[m + 2 * ORDER + 3] = wdt
    w[m + 3 * ORDER + 2] = -wdt
    w[m + 3 * ORDER + 3] = -(2.0 * zeta) * wdt
    w[m + 3 * ORDER + 4] = wdt
    norm = 0.0
    for i in range(ORDER):
        row = 0.0
        for j in range(ORDER):
            row += abs(w[m + i * ORDER + j])
        norm = max(norm, row)
    squarings = 0
    scale = 1.0
    while norm > 0.5 and squarings < 1100:
        norm *= 0.5
        scale *= 0.5
        squarings += 1
    for k in range(CELLS):
        w[m + k] *= scale
        w[e + k] = 0.0
        w[t + k] = 0.0
    for i in range(ORDER):
        w[e + i * ORDER + i] = 1.0
        w[t + i * ORDER + i] = 1.0
    for n in range(1, TERMS + 1 + squarings):
        left, right = (t, m) if n <= TERMS else (e, e)   # a Taylor term, then a squaring
        for i in range(ORDER):
            for j in range(ORDER):
                acc = 0.0
                for k in range(ORDER):
                    acc += w[left + i * ORDER + k] * w[right + k * ORDER + j]
                w[p + i * ORDER + j] = acc
        for k in range(CELLS):
            if n <= TERMS:
                w[t + k] = w[p + k] / n
                w[e + k] += w[t + k]
            else:
                w[e + k] = w[p + k]
    for k in range(COEFFICIENTS):        # back from j / w to j
        row, column = COEFFICIENT_CELLS[k]
        value = w[e + row * ORDER + column]
        if row == 3 and column != 3:
            value = value * omega
        elif row != 3 and column == 3:
            value = value / omega
        w[at + k] = value


@functools.lru_cache(maxsize=4096)
def update_coefficients(omega: float, zeta: float, drag: float, dt: float) -> tuple:
    """:func:`fill_update` of one candidate, as a tuple of the 14 coefficients (cached: the
    numpy step asks every step)."""
    w = [0.0] * (COEFFICIENTS + WORKSPACE)
    fill_update(w, 0, omega, zeta, drag, dt)
    return tuple(w[:COEFFICIENTS])


def thrust_limits(max_tilt, max_thrust_ratio, gravity):
    """``(tan(max_tilt), thrust cap, planar horizontal cap)`` per unit mass, m/s^2 but the
    first: the cap is ``max_thrust_ratio g``; the planar cap, the horizontal acceleration of
    a vehicle holding its altitude, ``min(g tan(max_tilt), sqrt(cap^2 - g^2))``."""
    tan_tilt = math.tan(max_tilt)
    cap = max_thrust_ratio * gravity
    return tan_tilt, cap, min(gravity * tan_tilt, math.sqrt(cap * cap - gravity * gravity))


def vertical_thrust(uz, gravity, cap, tan_tilt):
    """The vertical thrust per unit mass of a 3-D command ``uz`` (``uz + g`` clipped to ``[0,
    cap]``: altitude first) and the horizontal cap left, ``min(fz tan(max_tilt), sqrt(cap^2 -
    fz^2))``."""
    fz = min(max(uz + gravity, 0.0), cap)
    return fz, min(fz * tan_tilt, math.sqrt(cap * cap - fz * fz))
