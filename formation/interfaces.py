"""The abstract contracts every component implements, built-in or third-party.

This layer knows numpy arrays and nothing else: no YAML, no click, no pymoo.
Shapes use ``B`` for the batch (candidate design vectors simulated together),
``A`` for agents, ``D`` for the spatial dimension and ``O`` for obstacles. All
arrays are float64. A component never mutates the arrays it is given; the only
arrays it may write to are its own per-candidate ``state`` dictionary, which the
engine allocates through :meth:`init_state` and compacts when candidates finish.

Every component class sets

``name``
    The plug-in's registered name (its ``kind:`` in YAML). Set by the registry
    from the entry-point name; a class may set it too.
``params``
    A tuple of :class:`~formation.params.Param` declarations. The constructor
    accepts exactly these as keyword arguments and stores them verbatim as
    attributes. Tunable ones (and gains) also reach the batched method as
    ``(B,)`` arrays in a ``params`` mapping, because a design vector may set
    them per candidate.

and implements the one batched abstract method of its interface. A class may
also set ``kernels`` and implement ``kernel_pack``: compiled kernels of the
same arithmetic, for the compiled backend (:mod:`formation.kernels`).
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from functools import cached_property
from typing import Any, ClassVar, Mapping

import numpy as np

from .params import Param, bind_params

Params = Mapping[str, np.ndarray]
"""Per-candidate values of a component's tunable parameters, each ``(B,)``."""


class Component:
    """Base of every plug-in: declared parameters, stored verbatim.

    Subclasses set ``params`` and never override ``__init__`` without calling
    it. ``get_params()`` returns the keyword arguments needed to rebuild an
    identical instance (so scenarios round-trip to YAML).
    """

    name: ClassVar[str] = ""
    params: ClassVar[tuple[Param, ...]] = ()

    def __init__(self, **kwargs: Any):
        declared = [p for p in self.params if p.role != "gain"]
        values = bind_params(self.display_name(), declared, kwargs)
        for key, value in values.items():
            setattr(self, key, value)
        self.validate()

    @classmethod
    def display_name(cls) -> str:
        return cls.name or cls.__name__

    def validate(self) -> None:
        """Check relations between parameters; raise ``ValueError`` naming them."""

    def check_dimensions(self, agents: int, dim: int) -> None:
        """Check per-agent or per-axis parameters against the scenario's size.

        Raise ``ValueError("param_name: expected ...")``; the default checks
        nothing.
        """

    def get_params(self) -> dict[str, Any]:
        return {p.name: getattr(self, p.name) for p in self.params if p.role != "gain"}

    @classmethod
    def tunable_params(cls) -> tuple[Param, ...]:
        return tuple(p for p in cls.params if p.role == "tunable")

    @classmethod
    def gain_params(cls) -> tuple[Param, ...]:
        return tuple(p for p in cls.params if p.role == "gain")

    def tunable_values(self, params: Params, batch: int) -> dict[str, np.ndarray]:
        """Every tunable parameter per candidate, as the engine passes them.

        Parameters
        ----------
        params : mapping of str to ndarray (B,)
            Per-candidate values (a design's); a tunable missing from it takes
            the attribute's value, the scenario's.
        batch : int
            ``B``.

        Returns
        -------
        dict of str to ndarray, each shape (B,)
        """
        return {p.name: (np.asarray(params[p.name], dtype=np.float64) if p.name in params
                         else np.full(batch, float(getattr(self, p.name))))
                for p in self.tunable_params()}

    def init_state(self, batch: int) -> dict[str, np.ndarray]:
        """Per-candidate state arrays, each with leading dimension ``batch``."""
        return {}

    #: the compiled kernels of this class (a ``*Kernels`` description of
    #: :mod:`formation.kernels`), or ``None``: the model then runs on numpy
    kernels: ClassVar[Any] = None

    def kernel_pack(self, layout) -> Any:
        """The static numbers and per-candidate sizes the kernels read.

        Parameters
        ----------
        layout : formation.kernels.Layout
            The model's agents, dimension, obstacles and time step.

        Returns
        -------
        formation.kernels.Packed
            Raise :class:`formation.kernels.NoKernel` for an option the
            kernels do not cover. The default packs nothing.
        """
        from .kernels import Packed

        return Packed()

    def __repr__(self) -> str:
        args = ", ".join(f"{k}={v!r}" for k, v in self.get_params().items())
        return f"{type(self).__name__}({args})"


class StepContext:
    """Everything a component may read about one time step of a batch.

    Attributes
    ----------
    step : int
        Step index ``k``; ``t = k * dt``.
    t : float
        Time in s.
    positions, velocities : ndarray, shape (B, A, D)
        Agents' state in m and m/s.
    leader_position, leader_velocity : ndarray, shape (B, D)
        Virtual leader's state.
    obstacle_distance : ndarray, shape (B, O, A)
        Distance of each agent from each obstacle's core (centre for circles) in m.
    obstacle_direction : ndarray, shape (B, O, A, D)
        Unit vector from the obstacle's core towards each agent.
    obstacle_radius : ndarray, shape (B, O)
        Each candidate's distance from core to surface (a design may set it);
        clearance is ``distance - radius``. The constructor also takes ``(O,)``,
        one radius for every candidate.
    leader_obstacle_distance : ndarray, shape (B,)
        Leader's distance to the nearest obstacle core (``inf`` with none).
    leader_passed : ndarray of bool, shape (B,)
        The leader has passed every obstacle (latched per obstacle).
    mode : ndarray of int, shape (B,)
        Index of the active gain mode (set once the schedule has chosen).
    acceleration : ndarray, shape (B, A, D)
        Commanded, limited acceleration held over the step from ``t`` to ``t + dt``.
    saturated : ndarray of bool, shape (B, A)
        Whether the acceleration limit clipped each agent's command.
    filter_active : ndarray of bool, shape (B, A), or None
        The safety filter (``controller.filter``) changed the agent's command
        this step. ``None`` (as the three below) when the scenario has no filter.
    filter_change : ndarray, shape (B, A), or None
        How far the filter moved the command the agent gets, m/s^2: the norm
        of the limited filtered command minus the limited nominal one (the
        terms' sum); 0 where the filter left it alone.
    filter_infeasibility : ndarray, shape (B, A), or None
        How far from feasible the agent's filter problem was, m/s^2: the
        largest violation of a barrier constraint by the filtered command
        (0 when every constraint held).
    barrier : ndarray, shape (B,), or None
        The lowest barrier value over agents and barriers this step (m for
        the built-in ``cbf``; below 0: inside a safety margin). ``nan`` on a
        step whose command the filter did not compute (step 0 of the paper order).

    Pairwise quantities are computed on first use and shared by every term
    and check that reads them.
    """

    #: attributes that are not per-candidate (everything else has leading dimension B)
    shared = ("step", "t")

    def __init__(self, step, t, positions, velocities, leader_position, leader_velocity,
                 obstacle_distance, obstacle_direction, obstacle_radius, leader_obstacle_distance,
                 leader_passed):
        self.step = step
        self.t = t
        self.positions = positions
        self.velocities = velocities
        self.leader_position = leader_position
        self.leader_velocity = leader_velocity
        self.obstacle_distance = obstacle_distance
        self.obstacle_direction = obstacle_direction
        radius = np.asarray(obstacle_radius, dtype=np.float64)
        if radius.ndim == 1:            # one radius per obstacle, the same for every candidate
            radius = np.broadcast_to(radius, (positions.shape[0], radius.shape[0]))
        self.obstacle_radius = radius
        self.leader_obstacle_distance = leader_obstacle_distance
        self.leader_passed = leader_passed
        self.mode = None
        self.acceleration = None
        self.saturated = None
        self.filter_active = None
        self.filter_change = None
        self.filter_infeasibility = None
        self.barrier = None

    @property
    def batch(self) -> int:
        return self.positions.shape[0]

    @cached_property
    def relative_positions(self) -> np.ndarray:
        """``r_i - r_j``, shape (B, A, A, D)."""
        r = self.positions
        return r[:, :, None, :] - r[:, None, :, :]

    @cached_property
    def squared_distances(self) -> np.ndarray:
        """``|r_i - r_j|^2``, shape (B, A, A); the diagonal is ``inf``."""
        d2 = np.sum(self.relative_positions**2, axis=-1)
        idx = np.arange(d2.shape[1])
        d2[:, idx, idx] = np.inf
        return d2

    @cached_property
    def distances(self) -> np.ndarray:
        """``|r_i - r_j|``, shape (B, A, A); the diagonal is ``inf``."""
        return np.sqrt(self.squared_distances)

    @cached_property
    def clearance(self) -> np.ndarray:
        """Distance from each agent to each obstacle surface, shape (B, O, A)."""
        return self.obstacle_distance - self.obstacle_radius[:, :, None]

    @cached_property
    def leader_offset(self) -> np.ndarray:
        """``r_i - r_vl``, shape (B, A, D)."""
        return self.positions - self.leader_position[:, None, :]

    @cached_property
    def leader_distance(self) -> np.ndarray:
        """``|r_i - r_vl|``, shape (B, A)."""
        return np.sqrt(np.sum(self.leader_offset**2, axis=-1))

    def subset(self, keep: np.ndarray) -> "StepContext":
        """The same step restricted to candidates ``keep`` (computed caches included)."""
        other = object.__new__(StepContext)
        for key, value in self.__dict__.items():
            if key not in self.shared and isinstance(value, np.ndarray):
                value = value[keep]
            other.__dict__[key] = value
        return other


def column(values: np.ndarray) -> np.ndarray:
    """Reshape per-candidate values ``(B,)`` to ``(B, 1, 1)`` for broadcasting."""
    return values[:, None, None]


class Dynamics(Component, ABC):
    """The agents' motion model: advances positions and velocities by one step.

    Must not know controllers, obstacles or the leader: it maps state and a
    zero-order-held input to the next state.

    A subclass implements :meth:`step` (what the engine runs) and, for the
    stability analysis (``formation analyze``, the stability pre-filter),
    :meth:`derivative`: the continuous-time model that :meth:`step`
    discretises. :meth:`derivative_jacobian` is optional (the analysis
    differentiates :meth:`derivative` numerically without it). Each receives
    ``params``: the dynamics' tunable parameters (a drag or a mass a design
    may set, ``sets: dynamics.NAME``), one value per candidate.
    """

    @abstractmethod
    def step(self, positions: np.ndarray, velocities: np.ndarray, acceleration: np.ndarray,
             dt: float, params: Params) -> tuple[np.ndarray, np.ndarray]:
        """Advance by ``dt`` with ``acceleration`` held constant.

        Parameters
        ----------
        positions, velocities, acceleration : ndarray, shape (B, A, D)
        dt : float
            Step in s.
        params : mapping of str to ndarray (B,)
            Every tunable parameter, per candidate (row ``b`` is candidate
            ``b``'s); read these, not the attributes.

        Returns
        -------
        positions, velocities : ndarray, shape (B, A, D)
            New arrays; the inputs are left untouched.
        """

    def derivative(self, positions: np.ndarray, velocities: np.ndarray,
                   acceleration: np.ndarray, params: Params) -> tuple[np.ndarray, np.ndarray]:
        """Continuous-time right-hand side: the model :meth:`step` integrates.

        The analysis linearises this (and its Jacobian) round the formation's
        equilibrium; the sampled-loop verdict uses :meth:`step` itself. The
        default raises ``NotImplementedError``: the engine does not need it,
        the analysis does.

        Parameters
        ----------
        positions, velocities, acceleration : ndarray, shape (B, A, D)
            State and the commanded (limited) acceleration, m, m/s, m/s^2.
        params : mapping of str to ndarray (B,)
            Every tunable parameter, per candidate, as :meth:`step` gets them.

        Returns
        -------
        dr_dt, dv_dt : ndarray, shape (B, A, D)
            Time derivatives of positions (m/s) and velocities (m/s^2).
        """
        raise NotImplementedError(f"dynamics {self.display_name()} defines no derivative(): the "
                                  f"stability analysis needs its continuous-time model")

    def derivative_jacobian(self, positions: np.ndarray, velocities: np.ndarray,
                            acceleration: np.ndarray,
                            params: Params) -> tuple[np.ndarray, np.ndarray] | None:
        """Optional analytic derivative of :meth:`derivative` (used by ``formation.analysis``).

        With ``n = A * D`` and each candidate's state flattened as
        ``x = [positions.reshape(n), velocities.reshape(n)]`` (row-major over
        agents then axes) and its input as ``u = acceleration.reshape(n)``.
        ``params`` as for :meth:`derivative`.

        Returns
        -------
        (d_state, d_input) : tuple of ndarray, shapes (B, 2n, 2n) and (B, 2n, n), or None
            ``d_state[b] = d [dr/dt, dv/dt] / d x``, ``d_input[b] = d [dr/dt, dv/dt] / d u``.
            ``None`` (the default): the analysis uses central differences of
            :meth:`derivative` instead.
        """
        return None


class ControllerTerm(Component, ABC):
    """One additive acceleration term of the formation controller.

    Declares its weights as ``Param(role="gain")``; the engine passes the gains
    of the active mode in ``params``. The sign convention is the term's own:
    the returned array is added to the command as it is.
    """

    @abstractmethod
    def acceleration(self, ctx: StepContext, params: Params) -> np.ndarray:
        """Acceleration contribution in m/s^2, shape (B, A, D)."""

    def jacobian(self, ctx: StepContext, params: Params) -> tuple[np.ndarray, np.ndarray] | None:
        """Optional analytic derivative of :meth:`acceleration` (used by ``formation.analysis``).

        The derivative of this term's contribution with respect to every
        agent's position and velocity, the leader and the obstacles held
        fixed: ``d_r[b, i, k, j, l] = d acceleration[b, i, k] / d positions[b, j, l]``
        (1/s^2) and likewise ``d_v`` for velocities (1/s).

        Returns
        -------
        (d_r, d_v) : tuple of ndarray, each shape (B, A, D, A, D), or None
            ``None`` (the default) means "no analytic derivative here": the
            analysis differentiates :meth:`acceleration` numerically instead.
            A term may return ``None`` for a context it cannot differentiate
            (a geometry it does not know) and arrays otherwise.
        """
        return None

    def ring_acceleration(self, radius: np.ndarray, agents: int, params: Params) -> np.ndarray | None:
        """Optional closed form: this term's outward push on a regular ring round the leader.

        The ring: ``agents`` agents evenly spaced on a circle of ``radius``
        round the leader, all moving with the leader's velocity, no obstacle
        in play. A term implements this when, on such a ring, its
        contribution on every agent is the same radial push (no tangential
        part), so that the ring stays a candidate equilibrium. The analysis
        reports the radius at which the terms' pushes balance beside the
        equilibrium it solves for; a scenario with one term returning
        ``None`` gets no closed form (its equilibrium is still solved).

        Parameters
        ----------
        radius : ndarray, shape (B,)
            Ring radius, m.
        agents : int
        params : mapping of str to ndarray (B,)
            The term's tunables and gains, as :meth:`acceleration` receives them.

        Returns
        -------
        ndarray, shape (B,), or None
            Outward radial acceleration, m/s^2 (negative pulls inward);
            ``None`` (the default) when the term has no such closed form.
        """
        return None


class StatefulTerm(ControllerTerm):
    """A controller term with per-candidate state: integral action, filters, observers.

    ``init_state(batch)`` returns the term's state, a dict of writable arrays
    each leading with ``batch`` (zero at the start, as the compiled loop's
    ``Packed.state``); the engine keeps it from step to step and compacts it
    with the batch. :meth:`acceleration` updates it in place, once per
    control step, and returns the contribution. The stability analysis
    linearises memoryless terms only and refuses a scenario with one of these.
    """

    @abstractmethod
    def acceleration(self, ctx: StepContext, params: Params, state: dict[str, np.ndarray],
                     dt: float) -> np.ndarray:
        """Update ``state`` for this step and return the contribution, m/s^2, shape (B, A, D).

        Parameters
        ----------
        ctx : StepContext
            The step (``mode`` set; ``acceleration`` and ``saturated`` not yet).
        params : mapping of str to ndarray (B,)
            The term's gains of the active mode and its tunables.
        state : dict of str to ndarray
            The term's own per-candidate state (:meth:`init_state`), updated in place.
        dt : float
            Step in s: the command is held over it.
        """


class GainSchedule(Component, ABC):
    """Chooses which gain mode is active for each candidate.

    Class attribute ``modes`` names the modes in order (``("cruise",
    "avoidance")``); the first is the mode at the start. The scenario's gain
    table has one entry per mode.
    """

    modes: ClassVar[tuple[str, ...]] = ("cruise",)

    @abstractmethod
    def select(self, ctx: StepContext, params: Params, state: dict[str, np.ndarray]) -> np.ndarray:
        """Return the active mode index, shape (B,) int, updating ``state`` in place."""


class Leader(Component, ABC):
    """The virtual leader's trajectory, a function of time only."""

    @abstractmethod
    def state(self, t: float, batch: int) -> tuple[np.ndarray, np.ndarray]:
        """Position (m) and velocity (m/s) at time ``t``, each shape (B, D)."""


class Obstacle(Component, ABC):
    """Geometry of one obstacle: a core (a point for a circle) and a radius.

    The surface lies at the radius from the core, so clearance is core
    distance minus the radius. Subclasses set ``self.radius`` (m), the
    scenario's value; one whose radius is a tunable parameter gives every
    candidate's in :meth:`radius_of`. The geometry may depend on time (a
    moving obstacle: ``moves = True``); every method gets the time ``t`` and
    the obstacle's tunable parameters per candidate, ``params``.
    """

    radius: float
    #: the geometry depends on time (``measure`` reads ``t``); traces are then measured row by row
    moves: ClassVar[bool] = False

    @abstractmethod
    def measure(self, positions: np.ndarray, t: float,
                params: Params) -> tuple[np.ndarray, np.ndarray]:
        """Core distance and outward unit direction for points at time ``t``.

        Parameters
        ----------
        positions : ndarray, shape (B, N, D)
        t : float
            Time in s.
        params : mapping of str to ndarray (B,)
            Every tunable parameter, per candidate.

        Returns
        -------
        distance : ndarray, shape (B, N)
        direction : ndarray, shape (B, N, D)
        """

    def radius_of(self, params: Params, batch: int) -> np.ndarray:
        """Every candidate's core-to-surface distance, m, shape (B,); constant over a run.

        The default is ``self.radius`` for every candidate; an obstacle with
        a tunable radius returns ``params["radius"]``.
        """
        return np.full(batch, float(self.radius))

    def passed(self, position: np.ndarray, velocity: np.ndarray, t: float,
               params: Params) -> np.ndarray:
        """Whether a mover at ``position`` with ``velocity`` (B, D) is past the obstacle at ``t``.

        Default: the angle between the core-to-mover direction and the
        velocity is below 90 degrees, which for a fixed obstacle is "its
        distance from the core grows". A moving obstacle overrides it with
        the velocity relative to the core. Returns (B,) bool.
        """
        _, direction = self.measure(position[:, None, :], t, params)
        return np.sum(direction[:, 0, :] * velocity, axis=-1) > 0.0

    def measure_trace(self, positions: np.ndarray, times: np.ndarray,
                      params: Params) -> tuple[np.ndarray, np.ndarray]:
        """:meth:`measure` over a recorded run: row ``k`` of ``positions`` at ``times[k]``.

        Parameters
        ----------
        positions : ndarray, shape (T, N, D)
        times : ndarray, shape (T,)
        params : mapping of str to ndarray (T,)
            The run's tunables, one row per recorded step.

        Returns
        -------
        distance : ndarray, shape (T, N)
        direction : ndarray, shape (T, N, D)
        """
        times = np.asarray(times, dtype=np.float64)
        if not self.moves:
            return self.measure(positions, float(times[0]) if len(times) else 0.0, params)
        rows = [self.measure(positions[k:k + 1], float(t), _row_of(params, k))
                for k, t in enumerate(times)]
        if not rows:
            return self.measure(positions, 0.0, params)
        return (np.concatenate([d for d, _ in rows], axis=0),
                np.concatenate([u for _, u in rows], axis=0))

    def passed_trace(self, position: np.ndarray, velocity: np.ndarray, times: np.ndarray,
                     params: Params) -> np.ndarray:
        """:meth:`passed` over a recorded run, (T,) bool (not latched); arguments as
        :meth:`measure_trace`, ``position`` and ``velocity`` (T, D)."""
        times = np.asarray(times, dtype=np.float64)
        if not self.moves:
            return self.passed(position, velocity, float(times[0]) if len(times) else 0.0, params)
        return np.array([bool(self.passed(position[k:k + 1], velocity[k:k + 1], float(t),
                                          _row_of(params, k))[0])
                         for k, t in enumerate(times)], dtype=bool)


def _row_of(params: Params, k: int) -> dict[str, np.ndarray]:
    """Row ``k`` of every array of ``params``, as a batch of one."""
    return {name: values[k:k + 1] for name, values in params.items()}


class Limits(Component, ABC):
    """Actuation limits applied to the summed command before it is used."""

    @abstractmethod
    def limit(self, acceleration: np.ndarray, velocities: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Limit the command.

        Returns
        -------
        acceleration : ndarray, shape (B, A, D)
        saturated : ndarray of bool, shape (B, A)
        """

    def limit_speed(self, velocities: np.ndarray) -> np.ndarray:
        """Speed limit applied after each dynamics step (default: none)."""
        return velocities


class FailureCheck(Component, ABC):
    """A condition that ends a candidate's run as infeasible.

    Sets class attribute ``reason``: the failure string reported to users.
    """

    reason: ClassVar[str] = "failure"

    @abstractmethod
    def failed(self, ctx: StepContext) -> np.ndarray:
        """Bool array (B,): this candidate violates the condition at this step."""

    def margin(self, metrics: Mapping[str, np.ndarray]) -> np.ndarray | None:
        """A continuous constraint ``g <= 0`` from the run's final metrics, or ``None``.

        Optimisers that see failures as constraints use it instead of the
        bare pass/fail; ``g > 0`` must hold for every run this check fails.
        """
        return None


class Metric(Component, ABC):
    """A streaming per-candidate figure of merit.

    Sets ``result_name`` (the key in results), ``unit`` and ``sense``
    (``"min"`` or ``"max"``: which way is better). ``update`` sees every
    observed step once; ``value`` reads the final figure from ``state``.
    A metric with ``stops = True`` is a settling metric: ``done`` says when
    a candidate's outcome is known so the engine may stop it.
    """

    result_name: ClassVar[str] = ""
    unit: ClassVar[str] = "-"
    sense: ClassVar[str] = "min"
    stops: ClassVar[bool] = False

    @abstractmethod
    def update(self, ctx: StepContext, params: Params, state: dict[str, np.ndarray], dt: float) -> None:
        """Fold one observed step into ``state`` (in place)."""

    def value(self, state: dict[str, np.ndarray]) -> np.ndarray:
        """Final value per candidate, shape (B,)."""
        return state["value"]

    def done(self, state: dict[str, np.ndarray]) -> np.ndarray:
        """Bool (B,): the outcome is known and the run may stop."""
        return np.zeros(len(state["value"]), dtype=bool)


class SettlingMetric(Metric, ABC):
    """A metric that decides when a run has settled; ``value`` is the time in s.

    ``error(positions, velocities, leader_position, leader_velocity)`` gives
    the formation error signal
    that is compared with the tolerance; it is also used to plot the error over
    a recorded run.
    """

    stops = True
    unit = "s"

    def partial(self, state: dict[str, np.ndarray]) -> np.ndarray:
        """Settling time counted so far, (B,): defined even when not settled.

        Used to censor runs (a time cap stops a candidate once this reaches
        the cap) and as the objective of failed or never-settled runs when an
        optimiser sees failures as constraints. Never decreases.
        """
        return np.where(np.isnan(self.value(state)), 0.0, self.value(state))

    @abstractmethod
    def error(self, positions: np.ndarray, velocities: np.ndarray, leader_position: np.ndarray,
              leader_velocity: np.ndarray) -> np.ndarray:
        """Formation error, shape ``(...,)`` for arrays ``(..., A, D)`` / ``(..., D)``."""


class SafetyFilter(Component, ABC):
    """Changes the controller's summed command as little as needed to keep the agents safe.

    Applied by the engine after the controller terms' sum and before the
    limits (``controller.filter`` in a scenario; none by default). The engine
    records on the :class:`StepContext` what it did (``filter_active``,
    ``filter_change``, ``filter_infeasibility``, ``barrier``), so that
    ordinary metrics can read it.

    Class attribute ``report_metrics`` names metric plug-ins (``kind:``)
    that a scenario using the filter measures, added when its ``metrics:``
    section does not list them.
    """

    report_metrics: ClassVar[tuple[str, ...]] = ()

    def attach(self, limits: Limits, dynamics: Dynamics, dt: float) -> None:
        """Read static settings of the components the filter sits between (once, when built).

        Called when the scenario is built, with its limits, dynamics and time
        step. Raise ``ValueError("param_name: expected ...")`` (naming one of
        the filter's parameters when one is to blame) if the filter cannot
        work with them. The default reads nothing.
        """

    @abstractmethod
    def filter(self, ctx: StepContext, acceleration: np.ndarray, params: Params,
               state: dict[str, np.ndarray], dt: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The filtered command.

        Parameters
        ----------
        ctx : StepContext
            The step (``mode`` set; ``acceleration`` and ``saturated`` not yet).
        acceleration : ndarray, shape (B, A, D)
            The nominal command: the terms' sum, m/s^2. Not to be modified.
        params : mapping of str to ndarray (B,)
            The filter's tunable parameters.
        state : dict of str to ndarray
            The filter's own per-candidate state (:meth:`init_state`), in place.
        dt : float
            Step in s: the command is held over it.

        Returns
        -------
        acceleration : ndarray, shape (B, A, D)
            The filtered command, a new array; equal to the nominal one,
            bit for bit, where no barrier asks for a change.
        infeasibility : ndarray, shape (B, A)
            How far from feasible each agent's problem was (0 when feasible).
        barrier : ndarray, shape (B,)
            The lowest barrier value this step.
        """
