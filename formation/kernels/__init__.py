"""The kernel contract: how a plug-in gives the compiled backend its arithmetic.

Every interface of :mod:`formation.interfaces` has a numpy method (what the
numpy backend runs, batched) and may also have *kernels*: numba functions,
defined at module level with :func:`kernel`, that compute the same thing for
one candidate inside the compiled step loop. The built-ins use exactly this
contract (their kernels live in ``formation/plugins/*_kernels.py``); a third
party's plug-in does the same, or has no kernels and runs on numpy.

A plug-in class sets

``kernels``
    One of the ``*Kernels`` descriptions below: the kernels' import paths
    (``"package.module:function"``) and the step-context quantities each
    kernel reads, in order (:data:`READS`). Kernels are imported only when a
    model is compiled, so numba is never imported for the numpy backend.
``kernel_pack(layout)``
    Returns :class:`Packed`: the component's static numbers as one float64
    array (packed by the plug-in itself, in whatever order its kernels read
    them), and how many float64 of per-candidate ``state`` and ``scratch``
    it needs. Raise :class:`NoKernel` for an option the kernels don't cover.

Every kernel receives ``data`` (the packed numbers, ``(n,)``) and ``tune``
(this candidate's values of the component's ``tunable`` parameters, in
declaration order, ``(k,)``), then what its description lists. Arrays are
float64 (``saturated`` bool); positions and velocities are ``(A, D)``, the
leader's ``(D,)``, obstacle distances ``(O, A)``, directions ``(O, A, D)``.
Kernels must not allocate (the step loop runs without numba's reference
counting) and must follow the numpy method's order of operations where
bit-identical results matter; :mod:`formation.kernels.npmath` has numpy's
summation, minimum, maximum and power, ready to call.

A kernel belongs to the class that declares ``kernels``: a subclass that
overrides one of the numpy methods the kernels mirror (``mirrors``) without
declaring its own ``kernels`` has none, and runs on numpy, rather than
silently keep a kernel that no longer matches its arithmetic.
"""

from __future__ import annotations

import dataclasses
import functools
from dataclasses import dataclass, field
from typing import ClassVar

import numpy as np

from formation.errors import NoKernel

__all__ = ["Layout", "Packed", "NoKernel", "READS", "kernel", "TermKernels", "DynamicsKernels",
           "FilterKernels", "ScheduleKernels", "LeaderKernels", "ObstacleKernels", "LimitsKernels",
           "CheckKernels", "MetricKernels", "SettlingKernels", "resolve"]


@dataclass(frozen=True)
class Layout:
    """The sizes of a model a component may pack its numbers by."""

    agents: int
    dim: int
    obstacles: int
    dt: float


@dataclass
class Packed:
    """What :meth:`Component.kernel_pack` returns.

    Attributes
    ----------
    data : ndarray, shape (n,)
        Static numbers, float64, in the order the kernels read them.
    state : int
        float64 values of per-candidate state (kept from step to step; zero
        at the start unless the kernels' ``start`` writes it).
    scratch : int
        float64 values of per-candidate working memory (no meaning kept).
    """

    data: np.ndarray = field(default_factory=lambda: np.zeros(0))
    state: int = 0
    scratch: int = 0

    def __post_init__(self):
        self.data = np.ascontiguousarray(np.asarray(self.data, dtype=np.float64).reshape(-1))
        self.state, self.scratch = int(self.state), int(self.scratch)


#: what a kernel may read, by name (the names of :class:`formation.interfaces.StepContext`),
#: with what it is in the compiled loop
READS = {
    "t": "time of the step, s",
    "dt": "time step, s",
    "positions": "agents' positions (A, D)",
    "velocities": "agents' velocities (A, D)",
    "leader_position": "the leader's position (D,)",
    "leader_velocity": "the leader's velocity (D,)",
    "obstacle_distance": "each agent's distance from each obstacle's core (O, A)",
    "obstacle_direction": "unit vectors from the obstacles' cores to the agents (O, A, D)",
    "obstacle_radius": "each obstacle's core-to-surface distance (O,)",
    "leader_obstacle_distance": "the leader's distance to the nearest obstacle core",
    "leader_passed": "the leader has passed every obstacle (bool)",
    "mode": "index of the active gain mode (int)",
    "acceleration": "the command held over the step (A, D)",
    "saturated": "whether the limits clipped each agent's command (A,) bool",
    "closest_pair_distance": "the closest agent pair's distance",
    "min_clearance": "the smallest agent-to-obstacle-surface distance (inf without obstacles)",
    "state": "the component's per-candidate state (Packed.state,)",
    "scratch": "the component's per-candidate working memory (Packed.scratch,)",
    "power_workspace": "numpy's power loop and its buffers, for npmath.array_power",
    "sum_workspace": "buffers of numpy's pairwise summation, for npmath.pairwise_sum",
    "filter_active": "1.0 where the safety filter changed an agent's command, else 0.0 (A,)",
    "filter_change": "norm of the change the filter made to what each agent gets (A,)",
    "filter_infeasibility": "each agent's largest barrier violation left, 0 when feasible (A,)",
    "barrier": "the lowest barrier value of the step (nan when nothing was filtered)",
}


def kernel(function=None, **options):
    """Decorator for a plug-in's kernels: ``numba.njit(inline="always", error_model="numpy")``.

    ``error_model="numpy"`` gives numpy's division (``x / 0`` is ``inf`` or
    ``nan``, never an exception); ``inline="always"`` compiles the kernel
    into the step loop (a call that passes arrays costs more than most
    kernels). Without numba the function is returned unchanged.
    """
    settings = {"inline": "always", "error_model": "numpy", **options}

    def decorate(f):
        try:
            from numba import njit
        except ImportError:  # pragma: no cover - only without numba
            return f
        return njit(**settings)(f)

    return decorate(function) if function is not None else decorate


@dataclass(frozen=True)
class _Kernels:
    """Base of the descriptions: every field but ``reads`` is a kernel's import path."""

    reads: tuple[str, ...] = ()
    #: the numpy methods these kernels compute (a subclass overriding one loses the kernels)
    mirrors: ClassVar[tuple[str, ...]] = ()
    #: context names this interface may read
    readable: ClassVar[frozenset[str]] = frozenset(READS)

    def paths(self) -> dict[str, str]:
        """Role -> ``"module:function"`` of every kernel given."""
        return dict(self._paths)

    @functools.cached_property
    def _paths(self) -> dict[str, str]:     # a frozen description: found once (every run asks)
        given = ((f.name, getattr(self, f.name)) for f in dataclasses.fields(self))
        return {name: value for name, value in given
                if not name.endswith("reads") and value is not None}

    def missing(self, cls: type) -> str | None:
        """Why these kernels cannot stand for ``cls``'s numpy methods, or ``None``."""
        return None


_FILTER_READS = frozenset({"filter_active", "filter_change", "filter_infeasibility", "barrier"})
_CONTROL_READS = frozenset(READS) - {"acceleration", "saturated", "closest_pair_distance",
                                     "min_clearance", "mode"} - _FILTER_READS


@dataclass(frozen=True)
class TermKernels(_Kernels):
    """A controller term.

    ``accelerate(i, gain, data, tune, *reads) -> (ax, ay, az)``: agent ``i``'s
    contribution (``az`` unused in 2-D), ``gain`` the active mode's gain. A term
    that declares several gains gets one argument per gain, in declaration order
    (``accelerate(i, c1, c2, data, tune, *reads)``; plug-in API 3).
    ``prepare(data, tune, *prepare_reads)``, optional: once per step before
    the agents (e.g. fill ``scratch`` with values every agent needs, or
    advance a :class:`~formation.interfaces.StatefulTerm`'s ``state``, which
    is zero at the start and kept from step to step).
    """

    accelerate: str = ""
    prepare: str | None = None
    prepare_reads: tuple[str, ...] = ()
    mirrors: ClassVar = ("acceleration", "init_state")
    readable: ClassVar = _CONTROL_READS


@dataclass(frozen=True)
class FilterKernels(_Kernels):
    """A safety filter, between the terms' sum and the limits.

    ``apply(i, data, tune, *reads, ax, ay, az) -> (fx, fy, fz, infeasibility, barrier)``:
    agent ``i``'s filtered command from its nominal one, the largest barrier
    violation left (0 when feasible) and the agent's lowest barrier value.
    The loop records, as the numpy engine does, whether the command changed,
    the change to what the agent gets after the limits and the step's lowest
    barrier, for observers to read (``filter_*``, ``barrier``).

    Within a step the loop calls ``apply`` for agents ``0, 1, ..., A - 1`` in
    turn, with that step's state and the same ``scratch``, so a kernel may
    compute what all agents share once, at agent 0, and keep it in its
    scratch for the others (the built-in CBF does so with its pair rows).
    The generated loop and the conformance kit both keep this order.
    """

    apply: str = ""
    mirrors: ClassVar = ("filter",)
    readable: ClassVar = _CONTROL_READS


@dataclass(frozen=True)
class DynamicsKernels(_Kernels):
    """The motion model: ``step(data, tune, state, dt, r, v, a, r_next, v_next)`` writes every
    agent's next state with ``a`` held over ``dt`` (``reads`` is not used); ``start(data,
    tune, state)``, optional, once per candidate (e.g. coefficients of a tunable parameter)."""

    step: str = ""
    start: str | None = None
    mirrors: ClassVar = ("step",)


@dataclass(frozen=True)
class ScheduleKernels(_Kernels):
    """The gain schedule: ``select(data, tune, *reads) -> mode`` (int); state is kept in ``state``."""

    select: str = ""
    mirrors: ClassVar = ("select",)
    readable: ClassVar = _CONTROL_READS


@dataclass(frozen=True)
class LeaderKernels(_Kernels):
    """The leader: ``state(data, t, position, velocity)`` writes both (D,) arrays."""

    state: str = ""
    mirrors: ClassVar = ("state",)


@dataclass(frozen=True)
class ObstacleKernels(_Kernels):
    """An obstacle: ``measure(data, tune, t, x, y, z) -> (distance, dx, dy, dz)`` (the core
    distance and unit direction of a point at time ``t``, ``z`` 0 in 2-D) and
    ``radius(data, tune) -> float`` (once per candidate). ``passed(data, tune, t, x, y, z, vx,
    vy, vz) -> bool``, optional: the leader at ``(x, y, z)`` moving with ``v`` is past the
    obstacle; without it the loop uses the default rule, ``measure``'s direction . the
    leader's velocity > 0, so a class that overrides ``passed()`` without one has no kernels."""

    measure: str = ""
    radius: str = ""
    passed: str | None = None
    mirrors: ClassVar = ("measure", "passed", "radius_of")

    def missing(self, cls: type) -> str | None:
        """A class with a ``passed()`` of its own needs a ``passed`` kernel (the loop's default
        rule is the interface's)."""
        definers = [k for k in cls.__mro__ if "passed" in k.__dict__]
        if self.passed is None and len(definers) > 1:
            return (f"overrides passed() of {definers[-1].__qualname__} but its kernels name no "
                    f"passed kernel (the compiled loop would use the default rule)")
        return None


@dataclass(frozen=True)
class LimitsKernels(_Kernels):
    """The limits: ``limit(data, tune, ax, ay, az) -> (ax, ay, az, saturated)`` on one agent's
    command and ``limit_speed(data, tune, v_next)`` on every agent's new velocity."""

    limit: str = ""
    limit_speed: str = ""
    mirrors: ClassVar = ("limit", "limit_speed")


#: observers see step k while, in the paper's step order, the obstacle arrays already hold
#: step k + 1's measurements: they read the step's scalars instead
_OBSERVE_READS = frozenset(READS) - {"power_workspace", "obstacle_distance", "obstacle_direction"}


@dataclass(frozen=True)
class CheckKernels(_Kernels):
    """A failure check: ``failed(data, tune, *reads) -> bool``."""

    failed: str = ""
    mirrors: ClassVar = ("failed",)
    readable: ClassVar = _OBSERVE_READS


@dataclass(frozen=True)
class MetricKernels(_Kernels):
    """A metric: ``start(data, tune, state)`` once, ``update(data, tune, *reads)`` every observed
    step (``reads`` should include ``"state"``), ``value(data, tune, state) -> float`` at the end."""

    update: str = ""
    value: str = ""
    start: str | None = None
    mirrors: ClassVar = ("update", "value", "init_state")
    readable: ClassVar = _OBSERVE_READS


@dataclass(frozen=True)
class SettlingKernels(MetricKernels):
    """The settling metric: as :class:`MetricKernels`, and ``done(data, tune, state) -> bool``,
    ``partial(data, tune, state) -> float`` (the time counted so far). ``value`` is read only
    once ``done`` (and no check failed): the run's settling time is ``nan`` otherwise."""

    done: str = ""
    partial: str = ""
    mirrors: ClassVar = ("update", "value", "init_state", "done", "partial")


def _defining_class(cls: type, name: str) -> type | None:
    for klass in cls.__mro__:
        if name in klass.__dict__:
            return klass
    return None


#: (the class's MRO, the description expected, its kernels, its mirrored methods) -> why the
#: class cannot use its kernels, or None: every run composes its model, and checking a class
#: walks its MRO once per mirrored method
_CLASS_CHECKS: dict[tuple, str | None] = {}


def _why_not(cls: type, spec, expected: type) -> str | None:
    """Why ``cls`` cannot run on its kernels ``spec`` (a description of type ``expected``)."""
    name = f"{cls.__module__}.{cls.__qualname__}"
    if spec is None:
        return f"{name} has no kernels"
    if not isinstance(spec, expected):
        return f"{name}.kernels is a {type(spec).__name__}, expected {expected.__name__}"
    owner = _defining_class(cls, "kernels")
    mro = cls.__mro__
    for method in spec.mirrors:
        defined = _defining_class(cls, method)
        # anything ahead of the kernels' class in the MRO (a subclass, or a mixin) overrides it
        if defined is not None and mro.index(defined) < mro.index(owner):
            return (f"{name} overrides {method}() of {owner.__qualname__} without "
                    f"kernels of its own (the inherited ones no longer match)")
    unknown = [r for r in (*spec.reads, *getattr(spec, "prepare_reads", ()))
               if r not in spec.readable]
    if unknown:
        return (f"{name}.kernels reads {', '.join(map(repr, unknown))}, which "
                f"{expected.__name__} cannot read")
    if not spec.paths() or any(not path for path in spec.paths().values()):
        return f"{name}.kernels names no kernel for a required role"
    why = spec.missing(cls)
    return None if why is None else f"{name} {why}"


def _class_check(cls: type, expected: type) -> str | None:
    """:func:`_why_not`, remembered while the class, its kernels and its methods are the same."""
    spec = getattr(cls, "kernels", None)
    mirrored = tuple(getattr(cls, m, None) for m in getattr(spec, "mirrors", ()))
    key = (cls.__mro__, expected, spec, mirrored)     # the MRO starts with the class
    try:
        return _CLASS_CHECKS[key]
    except KeyError:
        why = _CLASS_CHECKS[key] = _why_not(cls, spec, expected)
        return why
    except TypeError:           # an unhashable description (not frozen): checked every time
        return _why_not(cls, spec, expected)


def resolve(component, expected: type, layout: Layout) -> tuple[_Kernels, Packed]:
    """The kernels of ``component`` and its packed numbers, or :class:`NoKernel` saying why not.

    Parameters
    ----------
    component
        A plug-in instance.
    expected : type
        The description its interface uses (e.g. :class:`TermKernels`).
    layout : Layout
    """
    cls = type(component)
    why = _class_check(cls, expected)
    if why is not None:
        raise NoKernel(why)
    packed = component.kernel_pack(layout)
    if not isinstance(packed, Packed):
        raise NoKernel(f"{cls.__module__}.{cls.__qualname__}.kernel_pack returned "
                       f"{type(packed).__name__}, expected Packed")
    return cls.kernels, packed
