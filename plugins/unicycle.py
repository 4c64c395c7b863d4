"""A fixed-wing vehicle's kinematics: the unicycle (with altitude in 3-D)."""

from __future__ import annotations

import math
from typing import ClassVar

import numpy as np

from formation.interfaces import Dynamics, column
from formation.kernels import DynamicsKernels, Packed
from formation.params import Param


#: below ``min_speed`` times this an agent has no heading of its own: one flying at
#: ``min_speed`` keeps its heading though its speed rounds to a hair below it
STALLED = 1.0 - 1e-6


#: the turn's half angle up to which :func:`half_turn` sums the series (beyond: ``math``)
SERIES_LIMIT = 0.2
#: Taylor coefficients of ``sin(h) / h`` and ``cos(h)`` in ``h^2``, to degree 5: the first
#: term left out is below 1e-17 of the sum for ``|h| <= SERIES_LIMIT``
SINC_SERIES = tuple((-1.0) ** k / math.factorial(2 * k + 1) for k in range(6))
COS_SERIES = tuple((-1.0) ** k / math.factorial(2 * k) for k in range(6))


class Unicycle(Dynamics):
    """Fixed-wing kinematics: a speed it cannot leave, a turn rate it cannot exceed.

    The state is the point mass's, positions and velocities; the heading is the
    direction of the horizontal velocity and the speed its norm, held in
    ``[min_speed, max_speed]``. The formation's acceleration command ``u`` is
    mapped the standard way with the heading ``t`` and its left normal ``n``:

    * the tangential component ``u . t``, clipped to ``+-max_acceleration``,
      changes the speed (which stops at ``min_speed`` and ``max_speed``);
    * the normal component over the speed, ``(u . n) / speed``, clipped to
      ``+-max_turn_rate``, is the turn rate.

    Both are held over the step. The speed is integrated exactly (a ramp that
    stops at a bound, :func:`clipped_ramp`), and the position moves along the
    circular arc of the step's turn ``w dt`` whose length is that exact path
    length: ``r += L sinc(w dt / 2) (t rotated by w dt / 2)``, ``v = s1 (t rotated
    by w dt)`` (the sine and cosine of the half turn by their series up to 0.2
    radian, :func:`half_turn`). The arc is exact for a held turn at constant speed, a straight
    line is the double integrator along the path (up to rounding), and the error
    of turning while the speed changes is of order ``a w dt^3``.

    An agent slower than ``min_speed`` at the start of a step (a run that starts
    at rest; by more than a millionth of it, :data:`STALLED`, so rounding does
    not count) has no heading to keep: it takes the direction of the command's
    horizontal part (``+x`` if that is zero) and the speed ``min_speed``. Such
    an agent is not at rest after the step: a fixed wing cannot stop.

    In 3-D the horizontal plane is the unicycle and the altitude a double
    integrator of ``u_z``, its climb rate held in ``+-max_climb_rate`` (clipped at
    the start of the step, then integrated exactly as the speed is).

    Parameters
    ----------
    min_speed, max_speed : float, m/s
        The horizontal speed's band (stall and top speed).
    max_turn_rate : float, rad/s
        Largest heading rate.
    max_acceleration : float, m/s^2
        Largest change of speed along the path.
    max_climb_rate : float, m/s
        Largest vertical speed (3-D only).

    Every parameter is tunable: a design or a robust study may set it per
    candidate (``sets: dynamics.max_turn_rate``).
    """

    params = (
        Param("min_speed", "m/s", "lowest horizontal speed (stall)", 3.0, lower=0.0,
              lower_open=True, role="tunable"),
        Param("max_speed", "m/s", "highest horizontal speed", 12.0, lower=0.0, lower_open=True,
              role="tunable"),
        Param("max_turn_rate", "rad/s", "largest heading rate", 0.6, lower=0.0, lower_open=True,
              role="tunable"),
        Param("max_acceleration", "m/s^2", "largest change of speed along the path", 2.0,
              lower=0.0, role="tunable"),
        Param("max_climb_rate", "m/s", "largest vertical speed (3-D)", 3.0, lower=0.0,
              role="tunable"),
    )
    #: configurations formation.testing checks: the defaults, and tight bounds that the
    #: kit's random states and commands hit (speed band, turn rate, acceleration, climb)
    conformance_params: ClassVar = [
        {},
        {"min_speed": 4.0, "max_speed": 6.0, "max_turn_rate": 0.2, "max_acceleration": 0.5,
         "max_climb_rate": 0.5},
        {"min_speed": 0.5, "max_speed": 40.0, "max_turn_rate": 3.0, "max_acceleration": 5.0},
    ]

    kernels = DynamicsKernels(step="formation.plugins.unicycle_kernels:unicycle")

    def validate(self):
        if self.max_speed < self.min_speed:
            raise ValueError(f"max_speed: expected at least min_speed = {self.min_speed:g} m/s, "
                             f"got {self.max_speed:g}")

    def kernel_pack(self, layout):
        """(dt, dt/2, dt^2/2), as :meth:`step` computes them; no state."""
        dt = float(layout.dt)
        return Packed([dt, 0.5 * dt, dt * dt / 2.0])

    def step(self, positions, velocities, acceleration, dt, params):
        bounds = _Bounds(params)
        heading, speed, along, rate = start_heading(velocities, acceleration, bounds)
        length, end_speed = clipped_ramp(speed, along, dt, dt * dt / 2.0, bounds.min_speed,
                                         bounds.max_speed)
        half = rate * (0.5 * dt)
        sinc, cs = half_turn(half)
        sn = half * sinc
        chord = length * sinc
        mx = cs * heading[..., 0] - sn * heading[..., 1]
        my = sn * heading[..., 0] + cs * heading[..., 1]
        r_next, v_next = np.empty_like(positions), np.empty_like(velocities)
        r_next[..., 0] = positions[..., 0] + chord * mx
        r_next[..., 1] = positions[..., 1] + chord * my
        v_next[..., 0] = end_speed * (cs * mx - sn * my)
        v_next[..., 1] = end_speed * (sn * mx + cs * my)
        if positions.shape[-1] == 3:
            climb = bounds.max_climb_rate
            vz = np.minimum(np.maximum(velocities[..., 2], -climb), climb)
            rise, v_next[..., 2] = clipped_ramp(vz, acceleration[..., 2], dt, dt * dt / 2.0,
                                                -climb, climb)
            r_next[..., 2] = positions[..., 2] + rise
        return r_next, v_next

    def derivative(self, positions, velocities, acceleration, params):
        """``r' = s t`` (with ``s``, ``t`` the start-of-step speed and heading :meth:`step`
        uses), ``v' = a t + w s n`` with ``a`` zero where the speed is at a bound and ``u . t``
        pushes past it; in 3-D ``z' = clip(v_z)``, ``v_z' = u_z`` (zero pushing past the
        climb limit)."""
        bounds = _Bounds(params)
        heading, speed, along, rate = start_heading(velocities, acceleration, bounds)
        along = np.where(((speed >= bounds.max_speed) & (along > 0.0))
                         | ((speed <= bounds.min_speed) & (along < 0.0)), 0.0, along)
        normal = np.stack([-heading[..., 1], heading[..., 0]], axis=-1)
        dr = np.array(velocities, dtype=np.float64)
        dv = np.array(acceleration, dtype=np.float64)
        dr[..., :2] = speed[..., None] * heading
        dv[..., :2] = along[..., None] * heading + (rate * speed)[..., None] * normal
        if positions.shape[-1] == 3:
            climb = bounds.max_climb_rate
            vz = np.minimum(np.maximum(velocities[..., 2], -climb), climb)
            uz = acceleration[..., 2]
            dr[..., 2] = vz
            dv[..., 2] = np.where(((vz >= climb) & (uz > 0.0)) | ((vz <= -climb) & (uz < 0.0)),
                                  0.0, uz)
        return dr, dv

    def conformance_velocities(self, velocities):
        """The velocities the model keeps under zero command (read by formation.testing):
        the horizontal speed clipped into the band (``+x`` at ``min_speed`` below it, as
        :meth:`step` starts a slow agent with no command), the climb rate clipped."""
        own = self.tunable_values({}, velocities.shape[0])
        heading, speed, _, _ = start_heading(velocities, np.zeros_like(velocities),
                                             _Bounds(own))
        kept = np.array(velocities, dtype=np.float64)
        kept[..., :2] = speed[..., None] * heading
        if velocities.shape[-1] == 3:
            climb = float(self.max_climb_rate)
            kept[..., 2] = np.clip(velocities[..., 2], -climb, climb)
        return kept


class _Bounds:
    """The tunable bounds per candidate, as (B, 1) columns over the agents."""

    def __init__(self, params):
        for name in ("min_speed", "max_speed", "max_turn_rate", "max_acceleration",
                     "max_climb_rate"):
            setattr(self, name, column(np.asarray(params[name], dtype=np.float64))[..., 0])


def start_heading(velocities, acceleration, bounds):
    """Every agent's heading direction and speed at the start of a step, and the command's
    tangential part and turn rate.

    The heading is the horizontal velocity ``w`` (below ``min_speed`` times :data:`STALLED`:
    the horizontal command, ``+x`` where it is zero), not normalised: the command's parts are
    ``(u . w) / |w|`` and ``(u x w) / (|w| s)``, with one division ``1 / |w|`` where the
    speed is inside its band (``s = |w|``), which keeps the kernel's chain of dependent
    operations short.

    Parameters
    ----------
    velocities, acceleration : ndarray, shape (B, A, D)
    bounds : _Bounds

    Returns
    -------
    heading : ndarray, shape (B, A, 2)
        The unit vector ``w / |w|``.
    speed : ndarray, shape (B, A)
        The horizontal speed clipped to ``[min_speed, max_speed]`` (``min_speed`` when slow).
    along, rate : ndarray, shape (B, A)
        The command's clipped tangential component (m/s^2) and turn rate (rad/s).
    """
    vx, vy = velocities[..., 0], velocities[..., 1]
    ux, uy = acceleration[..., 0], acceleration[..., 1]
    norm = np.sqrt(vx * vx + vy * vy)
    speed = np.minimum(np.maximum(norm, bounds.min_speed), bounds.max_speed)
    slow = norm < bounds.min_speed * STALLED
    command = np.sqrt(ux * ux + uy * uy)
    steered = slow & (command > 0.0)
    wx = np.where(slow, np.where(steered, ux, 1.0), vx)
    wy = np.where(slow, np.where(steered, uy, 0.0), vy)
    norm = np.where(slow, np.where(steered, command, 1.0), norm)
    speed = np.where(slow, bounds.min_speed, speed)
    accel, turn = bounds.max_acceleration, bounds.max_turn_rate
    with np.errstate(divide="ignore", invalid="ignore"):
        inverse = 1.0 / norm
        per_speed = np.where(speed == norm, inverse, 1.0 / speed)
        along = np.minimum(np.maximum((ux * wx + uy * wy) * inverse, -accel), accel)
        rate = np.minimum(np.maximum((uy * wx - ux * wy) * inverse * per_speed, -turn), turn)
        heading = np.stack([wx * inverse, wy * inverse], axis=-1)
    return heading, speed, along, rate


def clipped_ramp(start, rate, dt, dt2_half, low, high):
    """Distance and end value of ``x' = rate`` from ``start`` over ``dt``, held at a bound.

    ``x`` rises (falls) at ``rate`` until it reaches ``high`` (``low``) at ``t = (high -
    start) / rate`` and stays there: the distance is ``start t + rate t^2 / 2 + high (dt -
    t)``; within the band all step, ``start dt + rate dt^2 / 2``. ``start`` must lie in
    the band.

    Parameters
    ----------
    start, rate : ndarray, shape (B, A)
    dt, dt2_half : float
        The step and ``dt * dt / 2``, s and s^2.
    low, high : ndarray, shape (B, 1)

    Returns
    -------
    distance, end : ndarray, shape (B, A)
    """
    raw = start + rate * dt
    with np.errstate(divide="ignore", invalid="ignore"):
        t_high = (high - start) / rate
        t_low = (low - start) / rate
        to_high = start * t_high + rate * (t_high * t_high * 0.5) + high * (dt - t_high)
        to_low = start * t_low + rate * (t_low * t_low * 0.5) + low * (dt - t_low)
    inside = start * dt + rate * dt2_half
    above, below = raw > high, raw < low
    distance = np.where(above, to_high, np.where(below, to_low, inside))
    end = np.where(above, high, np.where(below, low, raw))
    return distance, np.broadcast_to(end, np.shape(distance)).copy()


def half_turn(half):
    """``sin(h) / h`` and ``cos(h)`` of every half turn ``h = w dt / 2`` (rad), (B, A) each.

    Up to :data:`SERIES_LIMIT` (every turn of a vehicle that turns less than 0.4 rad a
    step) their Taylor series in ``h^2`` (:func:`series`), as the kernel sums them: exact to
    rounding, the same operations on both sides and a fraction of ``sin`` and ``cos``'s
    cost; beyond it :func:`math.sin` and :func:`math.cos`, as the kernel calls them."""
    x = half * half
    sinc, cos = series(SINC_SERIES, x), series(COS_SERIES, x)
    wide = np.abs(half) > SERIES_LIMIT
    if wide.any():
        sn = _elementwise(math.sin, half[wide])
        sinc[wide] = sn / half[wide]
        cos[wide] = _elementwise(math.cos, half[wide])
    return sinc, cos


def series(c, x):
    """``c[0] + c[1] x + ... + c[5] x^5`` by Estrin's scheme (a shorter chain of dependent
    operations than Horner's rule), in the kernel's order."""
    x2 = x * x
    return (c[0] + c[1] * x) + x2 * ((c[2] + c[3] * x) + x2 * (c[4] + c[5] * x))


def _elementwise(function, values):
    """``function`` (a :mod:`math` function) of every element: what the kernel calls, where
    numpy's vectorised ``sin``/``cos`` may differ from it in the last bit."""
    flat = np.fromiter(map(function, values.reshape(-1).tolist()), dtype=np.float64,
                       count=values.size)
    return flat.reshape(values.shape)
