"""One RotorPy multirotor per agent, each tracking the formation's held acceleration command.

Every vehicle is a ``rotorpy.vehicles.multirotor.Multirotor`` (rigid body,
first-order motors, optional parasitic and rotor drag) driven by RotorPy's
``SE3Control`` at the inner rate (100 Hz by default), commanding motor speeds.
Over one formation step ``[t_k, t_k + dt)`` with the command ``u`` held, the
SE3 controller is given the flat outputs a point mass would follow from the
vehicle's measured state at ``t_k``:

    x(tau) = r_k + v_k tau + u tau^2 / 2,   x_dot = v_k + u tau,   x_ddot = u

in the formation's axes (x, y for a 2-D scenario), and altitude hold on z
(``z = altitude``, ``z_dot = z_ddot = 0``); yaw 0. The acceleration is the
feedforward, the SE3 position and velocity gains correct the deviation
within the step, and the reference is re-anchored at the measured state at
every formation step, so nothing but the formation controller steers the
swarm between steps. With an instantaneous attitude loop and no drag the
vehicle follows the point mass exactly.

With ``drag_feedforward`` the vehicle also cancels its own aerodynamic force,
as a model-based rotor-drag compensation does (Faessler, Franchi and Scaramuzza,
RA-L 2018): the feedforward becomes ``u - F_aero / m``, where ``F_aero`` is
RotorPy's parasitic drag, rotor (H-force) drag and translational lift of the
vehicle's own parameters at its measured attitude, body rates, rotor speeds and
ground velocity. The vehicle does not know the wind: in wind the drag of the
wind itself stays a disturbance the formation controller must reject. The
formation's acceleration bound then limits the formation command, not the
thrust spent holding speed against drag.

The attitude loop's speed is scaled by ``attitude_gain_scale`` ``K``: the SE3
attitude gains become ``kp_att K^2`` and ``kd_att K`` (natural frequency times
``K``, damping ratio kept). Gains alone saturate the motors from ``K`` of about 3
on the Hummingbird (a command reversal then demands torques the rotors cannot
give and the vehicle flips); ``inertia_scale = 1 / K^2`` keeps the torques of a
given attitude error, ``motor_speedup`` shortens the motor lag, and
``position_gain_scale`` speeds up the SE3 position loop (docs/flight.md).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from formation.flight.errors import FlightError

VEHICLES = ("crazyflie", "hummingbird")
"""RotorPy's parameter sets (``rotorpy.vehicles.<name>_params.quad_params``)."""

GRAVITY = 9.81
"""RotorPy's gravity, m/s^2."""


@dataclass(frozen=True)
class FlightSettings:
    """How the vehicles fly.

    Attributes
    ----------
    vehicle : {"crazyflie", "hummingbird"}
    wind : WindSpec
    aero : bool
        RotorPy's aerodynamic wrenches (parasitic drag, rotor drag, induced inflow,
        translational lift); wind acts only through them.
    attitude_gain_scale : float
        ``K`` above; 1 is RotorPy's tuning.
    motor_speedup : float
        RotorPy's motor time constant ``tau_m`` divided by this (1: the parameter set's).
    inertia_scale : float
        The moments of inertia times this (1: the parameter set's). ``1 / K^2`` with
        ``attitude_gain_scale`` ``K`` keeps the torques of a given attitude error, so a
        fast attitude loop does not saturate the motors.
    position_gain_scale : float
        ``P``: the SE3 position and velocity gains become ``kp_pos P^2`` and ``kd_pos P``
        (the deviation from the step's point-mass reference corrected ``P`` times faster).
    inner_rate : float
        SE3 controller rate, Hz; the formation's ``dt`` must be a whole number of its steps.
    altitude : float
        Altitude held, m (a 2-D scenario's plane).
    drag_feedforward : bool
        Each vehicle cancels its own modelled aerodynamic force at its ground velocity
        (above); no effect with ``aero`` off.
    disturbance_observer : float
        Time constant ``T`` of the disturbance estimate, s (above); 0 for none.
    """

    vehicle: str
    wind: object
    aero: bool = True
    attitude_gain_scale: float = 1.0
    inner_rate: float = 100.0
    motor_speedup: float = 1.0
    inertia_scale: float = 1.0
    position_gain_scale: float = 1.0
    altitude: float = 10.0
    drag_feedforward: bool = True
    disturbance_observer: float = 0.0

    def as_dict(self) -> dict:
        return {"vehicle": self.vehicle, "wind": str(self.wind), "aero": self.aero,
                "attitude_gain_scale": self.attitude_gain_scale, "motor_speedup": self.motor_speedup,
                "inertia_scale": self.inertia_scale,
                "position_gain_scale": self.position_gain_scale,
                "inner_rate": self.inner_rate,
                "altitude": self.altitude, "drag_feedforward": self.drag_feedforward,
                "disturbance_observer": self.disturbance_observer}


def vehicle_params(settings: FlightSettings) -> dict:
    """RotorPy's parameter dict of ``settings.vehicle``, attitude gains and motor lag scaled (a copy)."""
    import importlib

    if settings.vehicle not in VEHICLES:
        raise FlightError(f"vehicle: expected one of {', '.join(VEHICLES)}, got {settings.vehicle!r}")
    module = importlib.import_module(f"rotorpy.vehicles.{settings.vehicle}_params")
    params = dict(module.quad_params)
    scale = float(settings.attitude_gain_scale)
    params["kp_att"] = params["kp_att"] * scale ** 2
    params["kd_att"] = params["kd_att"] * scale
    params["tau_m"] = params["tau_m"] / float(settings.motor_speedup)
    for axis in ("Ixx", "Iyy", "Izz", "Ixy", "Ixz", "Iyz"):
        params[axis] = params[axis] * float(settings.inertia_scale)
    return params


def inner_steps(dt: float, inner_rate: float) -> int:
    """How many vehicle steps make one formation step; ``dt * inner_rate`` must be whole."""
    count = round(dt * inner_rate)
    if count < 1 or abs(count - dt * inner_rate) > 1e-9 * max(1.0, dt * inner_rate):
        raise FlightError(f"inner rate: expected a rate in Hz that divides the scenario's "
                          f"dt = {dt:g} s into whole steps, got {inner_rate:g} Hz")
    return count


class Fleet:
    """The vehicles of every candidate still flying, rows ``(B, A)``.

    Parameters
    ----------
    settings : FlightSettings
    positions, velocities : ndarray, shape (B, A, D)
        The scenario's initial state (``D`` 2 or 3); vehicles start level at hover.
    dt : float
        The formation's step, s.
    """

    def __init__(self, settings: FlightSettings, positions: np.ndarray, velocities: np.ndarray,
                 dt: float):
        from rotorpy.controllers.quadrotor_control import SE3Control
        from rotorpy.vehicles.multirotor import Multirotor

        self.settings = settings
        self.dim = positions.shape[-1]
        self.dt = dt
        self.substeps = inner_steps(dt, settings.inner_rate)
        params = vehicle_params(settings)
        # RotorPy's RK45 with its error control, first trying one step per control period
        integrator = {"method": "RK45", "first_step": dt / self.substeps}
        self.vehicle = Multirotor(params, control_abstraction="cmd_motor_speeds", aero=settings.aero,
                                  integrator_kwargs=integrator)
        self.controller = SE3Control(params)
        self.mass = float(params["mass"])
        self.compensate = bool(settings.drag_feedforward and settings.aero)
        position_scale = float(settings.position_gain_scale)
        self.controller.kp_pos = self.controller.kp_pos * position_scale ** 2
        self.controller.kd_pos = self.controller.kd_pos * position_scale
        hover = np.sqrt(params["mass"] * GRAVITY / (params["num_rotors"] * params["k_eta"]))
        self.states = [[self._initial(r, v, hover, params["num_rotors"]) for r, v in zip(rows, vrows)]
                       for rows, vrows in zip(positions, velocities)]
        inner_dt = dt / self.substeps
        self.winds = [[settings.wind.make(inner_dt, settings.altitude) for _ in rows]
                      for rows in positions]
        self.estimates = [[np.zeros(3) for _ in rows] for rows in positions]
        """Each vehicle's disturbance estimate, m/s^2, world frame."""
        self.peak_altitude_error = np.zeros(len(positions))
        """Largest altitude deviation of any agent, m, per candidate (B,)."""
        self.rows = np.arange(len(positions))

    def _initial(self, position, velocity, hover: float, rotors: int) -> dict:
        x, v = np.zeros(3), np.zeros(3)
        x[2] = self.settings.altitude
        x[:self.dim], v[:self.dim] = position, velocity
        return {"x": x, "v": v, "q": np.array([0.0, 0.0, 0.0, 1.0]), "w": np.zeros(3),
                "wind": np.zeros(3), "rotor_speeds": np.full(rotors, hover)}

    def keep(self, kept: np.ndarray) -> None:
        """Drop the rows whose candidates finished; ``kept`` (B_rows,) bool."""
        rows = np.flatnonzero(kept)
        self.states = [self.states[i] for i in rows]
        self.winds = [self.winds[i] for i in rows]
        self.estimates = [self.estimates[i] for i in rows]
        self.rows = self.rows[rows]

    def state(self) -> tuple[np.ndarray, np.ndarray]:
        """Measured positions and velocities in the formation's axes, each (B, A, D)."""
        positions = np.array([[s["x"][:self.dim] for s in row] for row in self.states])
        velocities = np.array([[s["v"][:self.dim] for s in row] for row in self.states])
        return positions, velocities

    def fly(self, t0: float, acceleration: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Fly one formation step from ``t0`` with ``acceleration`` (B, A, D) held; the new state."""
        h = self.dt / self.substeps
        for b, (row, winds, estimates) in enumerate(zip(self.states, self.winds, self.estimates)):
            for a, (start, wind) in enumerate(zip(row, winds)):
                row[a] = self._track(start, wind, estimates[a], acceleration[b, a], t0, h,
                                     self.rows[b])
        return self.state()

    def _track(self, state: dict, wind, estimate: np.ndarray, command: np.ndarray, t0: float,
               h: float, row: int) -> dict:
        """One vehicle over one formation step: the SE3 loop on the point-mass flat outputs.

        ``estimate`` (3,), the vehicle's disturbance estimate, is updated in place.
        """
        observe = self.settings.disturbance_observer > 0
        blend = 1.0 - np.exp(-h / self.settings.disturbance_observer) if observe else 0.0
        r0, v0 = state["x"].copy(), state["v"].copy()
        u = np.zeros(3)
        u[:self.dim] = command
        hold = self.dim == 2
        for i in range(self.substeps):
            tau = i * h
            flat = {"x": r0 + v0 * tau + 0.5 * u * tau ** 2, "x_dot": v0 + u * tau, "x_ddot": u.copy(),
                    "x_dddot": np.zeros(3), "x_ddddot": np.zeros(3), "yaw": 0.0, "yaw_dot": 0.0,
                    "yaw_ddot": 0.0}
            if hold:
                flat["x"][2], flat["x_dot"][2] = self.settings.altitude, 0.0
            modelled = aero_force(self.vehicle, state) / self.mass if self.compensate else 0.0
            flat["x_ddot"] = flat["x_ddot"] - modelled - estimate
            if observe:
                modelled = modelled + self._thrust_and_gravity(state)
                before = state["v"].copy()
            state["wind"] = wind.update(t0 + tau, state["x"])
            control = self.controller.update(t0 + tau, state, flat)
            state = self.vehicle.step(state, control, h)
            if observe:
                estimate += blend * ((state["v"] - before) / h - modelled - estimate)
            if hold:
                self.peak_altitude_error[row] = max(self.peak_altitude_error[row],
                                                    abs(state["x"][2] - self.settings.altitude))
        return state

    def _thrust_and_gravity(self, state: dict) -> np.ndarray:
        """The acceleration the vehicle's rotors and gravity give it, world frame, m/s^2 (3,)."""
        from scipy.spatial.transform import Rotation

        thrust = self.vehicle.k_eta * float(np.sum(state["rotor_speeds"] ** 2))
        return Rotation.from_quat(state["q"]).as_matrix()[:, 2] * thrust / self.mass - \
            np.array([0.0, 0.0, GRAVITY])


def aero_force(vehicle, state: dict) -> np.ndarray:
    """The aerodynamic force RotorPy's ``vehicle`` would feel in still air, world frame, N (3,).

    RotorPy's own terms (``Multirotor.compute_body_wrench`` with aerodynamics on):
    parasitic drag ``-|v_b| C_D v_b``, rotor drag ``-omega_i K_d v_i`` at each hub
    (``v_i`` the hub's airspeed, body rates included) and translational lift
    ``k_h (v_ix^2 + v_iy^2)`` along the body z axis, with the body airspeed ``v_b``
    the ground velocity seen in the body frame.
    """
    from scipy.spatial.transform import Rotation

    rotation = Rotation.from_quat(state["q"]).as_matrix()
    body_airspeed = rotation.T @ state["v"]
    hubs = body_airspeed[:, None] + np.cross(state["w"], vehicle.rotor_geometry).T
    parasitic = -np.linalg.norm(body_airspeed) * (vehicle.drag_matrix @ body_airspeed)
    rotor = -(vehicle.rotor_drag_matrix @ hubs) @ state["rotor_speeds"]
    lift = np.array([0.0, 0.0, vehicle.k_h * float(np.sum(hubs[0] ** 2 + hubs[1] ** 2))])
    return rotation @ (parasitic + rotor + lift)
