"""The conformance kit: the suite every plug-in passes, built-in or third-party.

A plug-in author calls it from their own tests::

    import formation.testing

    def test_my_term_conforms():
        formation.testing.check_plugin(MyTerm, group="terms", params={"reach": 12.0})

    def test_everything_installed_conforms():
        formation.testing.check_registered()          # every group but optimisers

The toolkit's own ``tests/test_conformance.py`` runs exactly the same checks
on every registered plug-in, so what passes here is what the engine relies
on. Every check raises :class:`AssertionError` with a message that says which
method broke which rule, with the shapes involved and the configuration being
checked, e.g. ``MyTerm.acceleration returned shape (3, 4) but the contract is
(B, A, D) = (3, 4, 2) [params={}, D=2, O=1]``.

What is checked
---------------
For every component (any group):

- the class subclasses its group's interface and is concrete; ``params`` is a
  tuple of :class:`~formation.params.Param` with unique names; gains
  (``role="gain"``) only on controller terms;
- **parameters round-trip**: ``cls(**inst.get_params()).get_params()`` equals
  ``inst.get_params()``, and the values are YAML-serialisable
  (``yaml.safe_dump``, then the toolkit's strict loader, loads back equal);
- **bad parameters are refused with PluginError**: an unknown keyword; a
  missing required parameter; a number outside its declared interval; a
  string outside its choices; a non-boolean for a ``bool``;
- **no mutation of inputs**: every input array is compared with a copy after
  the call; then the call is repeated with every input (and every cached
  pairwise quantity of the context) made read-only with
  ``setflags(write=False)``, which turns an in-place write into an error;
  the two calls must agree exactly (determinism);
- **batch equals one-by-one exactly**: the batched call is repeated for each
  candidate alone (batch of one) and the rows compared with
  ``np.array_equal``; for stateful components (schedules, metrics) over a
  whole synthetic run, including a run whose batch is compacted half-way
  (finished candidates removed, as the engine does);
- the sample parameters pass ``check_dimensions(A, D)`` for each size checked;
- outputs are ``numpy.ndarray`` of the contract's shape and dtype (float64
  for numbers, bool for masks, an integer dtype for modes) and finite on
  valid input.

Per group:

``terms`` (:class:`~formation.interfaces.ControllerTerm`)
    ``acceleration(ctx, params)`` is (B, A, D) float64 and finite; ``params``
    holds every gain and tunable as (B,) arrays, different per candidate.
``schedules`` (:class:`~formation.interfaces.GainSchedule`)
    ``modes`` is a non-empty tuple of unique strings; ``init_state`` arrays
    lead with B; ``select`` returns (B,) integers in ``range(len(modes))``.
``dynamics`` (:class:`~formation.interfaces.Dynamics`)
    ``step`` returns new (B, A, D) float64 arrays sharing no memory with its
    inputs; rest with zero input stays at rest; zero input keeps velocity
    (unless the instance sets ``conformance_dissipative = True``, e.g. drag).
``leaders`` (:class:`~formation.interfaces.Leader`)
    ``state(t, batch)`` gives (batch, D) position and velocity, D in {2, 3},
    every row equal (a function of time only), earlier results unchanged by
    later calls, velocity the (right) derivative of position.
``obstacles`` (:class:`~formation.interfaces.Obstacle`)
    ``radius`` is a finite float >= 0; ``measure`` gives (B, N) distances >= 0
    and (B, N, D) unit directions pointing away from the core (a small step
    along them does not bring a point closer); ``passed`` is (B,) bool.
``limits`` (:class:`~formation.interfaces.Limits`)
    ``limit`` gives (B, A, D) float64 and (B, A) bool; unsaturated agents keep
    their command exactly; no command norm grows; limiting twice changes
    nothing more (to rounding); an instance with a numeric ``max_acceleration``
    (``max_speed``) never exceeds it; ``limit_speed`` gives (B, A, D) float64.
``checks`` (:class:`~formation.interfaces.FailureCheck`)
    ``failed(ctx)`` is (B,) bool; ``reason`` a non-empty string.
``metrics`` (:class:`~formation.interfaces.Metric`)
    ``result_name`` a non-empty identifier (``settling_time`` exactly for a
    :class:`~formation.interfaces.SettlingMetric`, never for another);
    ``sense`` ``"min"`` or ``"max"``; ``init_state`` arrays lead with B;
    after each ``update``, ``value`` is (B,) float64 (``nan`` and ``inf``
    allowed: "not reached", "no obstacle") and ``done`` (B,) bool; a settling
    metric's ``error`` maps (B, A, D) to (B,) finite, and its ``partial``
    is (B,) finite and never decreases over a run.

Contexts
--------
Contexts are :class:`~formation.interfaces.StepContext` objects built directly
(as the engine builds them), with batch B = 3, agents A = 4, dimension D = 2
and 3 (a class that supports only some sets ``conformance_dims = (2,)``),
and O = 0, 1 and 2 built-in circles that no agent touches; leader state,
obstacle passage and mode differ per candidate. As in the engine, a term
sees ``ctx.mode`` but not yet ``ctx.acceleration`` / ``ctx.saturated``
(``None``); a schedule sees neither; checks and metrics see all three.
:func:`make_context` and :func:`make_run` build them for your own tests.

Parameters for the check
------------------------
A plug-in with required parameters needs sample values: pass ``params=``
(a dict, or a list of dicts to check several configurations), or give the
class a ``conformance_params`` attribute (or classmethod) holding the same;
``params=`` wins. Without either, the defaults are used. Unless ``dims=`` or
``conformance_dims`` says otherwise, a configuration whose vector parameters
have D = 2 or 3 components is checked in D dimensions only (give one
configuration per dimension); per-agent parameters must be sized for A = 4
agents.
"""

from __future__ import annotations

import inspect
import math
from dataclasses import dataclass, field
from typing import Any, Iterable, Mapping, Sequence

import numpy as np
import yaml

from .errors import PluginError
from .interfaces import (Component, ControllerTerm, Dynamics, FailureCheck, GainSchedule, Leader,
                         Limits, Metric, Obstacle, SettlingMetric, StepContext)
from .params import Param

__all__ = ["check_plugin", "check_registered", "registered_plugins", "make_context", "make_run",
           "ConformanceReport", "INTERFACES", "BATCH", "AGENTS"]

#: interface of each registry group the kit knows how to check
INTERFACES: dict[str, type] = {
    "dynamics": Dynamics,
    "terms": ControllerTerm,
    "schedules": GainSchedule,
    "leaders": Leader,
    "obstacles": Obstacle,
    "limits": Limits,
    "checks": FailureCheck,
    "metrics": Metric,
}
BATCH = 3
AGENTS = 4
DIMS = (2, 3)
OBSTACLE_COUNTS = (0, 1, 2)
DT = 0.1
RUN_STEPS = 120

#: fields of StepContext passed to its constructor, in order
_CTX_FIELDS = ("step", "t", "positions", "velocities", "leader_position", "leader_velocity",
               "obstacle_distance", "obstacle_direction", "obstacle_radius",
               "leader_obstacle_distance", "leader_passed")
_CTX_LATE = ("mode", "acceleration", "saturated")
_CTX_CACHED = ("relative_positions", "squared_distances", "distances", "clearance",
               "leader_offset", "leader_distance")


@dataclass
class ConformanceReport:
    """What :func:`check_plugin` checked (it raises on the first failure).

    Attributes
    ----------
    cls : type
    group : str
    configurations : list of dict
        Parameter sets the class was built with.
    checks : list of str
        Names of the checks that passed, in order.
    """

    cls: type
    group: str
    configurations: list = field(default_factory=list)
    checks: list = field(default_factory=list)

    def __str__(self) -> str:
        return (f"{self.cls.__name__} ({self.group}): {len(self.checks)} checks passed over "
                f"{len(self.configurations)} configuration(s)")


# -- public entry points -------------------------------------------------------

def check_plugin(cls: type, group: str | None = None, params: Mapping | Sequence[Mapping] | None = None,
                 *, seed: int = 0, dims: Sequence[int] | None = None) -> ConformanceReport:
    """Run the conformance suite on one plug-in class.

    Parameters
    ----------
    cls : type
        The component class (not an instance).
    group : str, optional
        Registry group (``"terms"``, ``"metrics"``, ...); inferred from the
        interface the class subclasses when omitted.
    params : dict or list of dict, optional
        Constructor keyword arguments to check with (several configurations
        as a list). Defaults to ``cls.conformance_params``, else ``{}``.
    seed : int
        Seed of the random contexts (the checks are deterministic for a seed).
    dims : sequence of int, optional
        Spatial dimensions to check; defaults to ``cls.conformance_dims``.
        Without either, a configuration whose vector parameters
        (``kind="vector"`` or ``"vectors"``) have 2 or 3 components is checked
        in that dimension, any other in both 2 and 3.

    Returns
    -------
    ConformanceReport

    Raises
    ------
    AssertionError
        The first broken rule, with what was expected and what was found.
    """
    if not isinstance(cls, type):
        raise TypeError(f"check_plugin expects a class, got {cls!r}")
    group = _resolve_group(cls, group)
    report = ConformanceReport(cls, group)
    _check_class(cls, group, report)
    configurations = _configurations(cls, params)
    if dims is None:
        dims = getattr(cls, "conformance_dims", None)
    for number, kwargs in enumerate(configurations):
        report.configurations.append(dict(kwargs))
        rng = np.random.default_rng([seed, number])
        checker = _Checker(cls, group, kwargs, rng, report)
        checker.construct()
        checker.round_trip()
        checker.bad_params()
        checker.run(tuple(dims) if dims is not None else _dims_of(cls, kwargs))
    return report


def _dims_of(cls: type, kwargs: Mapping) -> tuple[int, ...]:
    """The dimensions a configuration is checked in: its vectors' length, if that is 2 or 3."""
    lengths = set()
    for p in cls.params:
        value = kwargs.get(p.name)
        if p.kind == "vector" and isinstance(value, (list, tuple)):
            lengths.add(len(value))
        elif p.kind == "vectors" and isinstance(value, (list, tuple)):
            lengths.update(len(v) for v in value if isinstance(v, (list, tuple)))
    return tuple(d for d in DIMS if d in lengths) or DIMS


def registered_plugins(group: str | None = None, registry=None,
                       exclude: Iterable[str] = ("optimisers",)) -> list[tuple[str, str]]:
    """``(group, name)`` of every registered plug-in the kit checks.

    Parameters
    ----------
    group : str, optional
        One group; all groups (less ``exclude``) when omitted.
    registry : formation.registry.Registry, optional
        Defaults to the process-wide registry.
    """
    registry = registry or _default_registry()
    if group is not None:
        groups = [group]
    else:
        from .registry import GROUPS

        groups = [g for g in GROUPS if g not in set(exclude)]
    return [(g, name) for g in groups for name in registry.names(g)]


def check_registered(group: str | None = None, name: str | None = None, *, registry=None,
                     seed: int = 0, exclude: Iterable[str] = ("optimisers",)) -> dict:
    """Run :func:`check_plugin` on every registered plug-in (of ``group``, or named ``name``).

    Each is checked with its class's ``conformance_params``. A plug-in that
    fails to load counts as failing. Every plug-in is checked even when an
    earlier one fails; the failures are then raised together.

    Returns
    -------
    dict of (group, name) to ConformanceReport

    Raises
    ------
    AssertionError
        Listing every failing plug-in with its distribution and message.
    """
    registry = registry or _default_registry()
    targets = registered_plugins(group, registry, exclude)
    if name is not None:
        targets = [(g, n) for g, n in targets if n == name]
        if not targets:
            where = f"group {group!r}" if group else "any group"
            raise AssertionError(f"no plug-in named {name!r} is registered in {where}")
    reports, failures = {}, []
    entries = {(e.group, e.name): e for g in {g for g, _ in targets} for e in registry.entries(g)}
    for g, n in targets:
        entry = entries[(g, n)]
        try:
            cls = registry.get(g, n)
            reports[(g, n)] = check_plugin(cls, g, seed=seed)
        except (AssertionError, PluginError) as exc:
            failures.append(f"{g}:{n} (distribution {entry.distribution!r}, {entry.value}): {exc}")
    if failures:
        raise AssertionError(f"{len(failures)} of {len(targets)} plug-in(s) fail the conformance "
                             "suite:\n" + "\n".join(failures))
    return reports


def make_context(rng: np.random.Generator | int | None = None, *, batch: int = BATCH,
                 agents: int = AGENTS, dim: int = 2, obstacles: int = 1, stage: str = "observe",
                 modes: int = 2, step: int = 0, dt: float = DT) -> StepContext:
    """A random, valid :class:`StepContext` as the engine would build it.

    Agents sit on a jittered ring (at least about 2 m apart) round a leader
    whose state differs per candidate; ``obstacles`` built-in circles lie
    clear of every agent.

    Parameters
    ----------
    stage : {"observe", "control", "schedule"}
        ``observe``: ``mode``, ``acceleration`` and ``saturated`` set (what
        checks and metrics see); ``control``: ``mode`` set, the other two
        ``None`` (what terms see); ``schedule``: all three ``None``.
    modes : int
        Number of gain modes ``mode`` is drawn from.
    """
    rng = np.random.default_rng(rng)
    leader_r = rng.uniform(-20.0, 20.0, (batch, dim))
    leader_v = rng.uniform(-5.0, 5.0, (batch, dim))
    offsets = _ring(rng, batch, agents, dim)
    positions = leader_r[:, None, :] + offsets
    velocities = leader_v[:, None, :] + rng.normal(0.0, 1.0, (batch, agents, dim))
    circles = _circles(rng, positions, leader_r, obstacles)
    ctx = _context(step, step * dt, positions, velocities, leader_r, leader_v, circles,
                   passed=rng.random(batch) < 0.5)
    if stage in ("observe", "control"):
        ctx.mode = rng.integers(0, modes, batch).astype(np.int64)
    if stage == "observe":
        ctx.acceleration = rng.normal(0.0, 1.5, (batch, agents, dim))
        ctx.saturated = rng.random((batch, agents)) < 0.3
    elif stage not in ("control", "schedule"):
        raise ValueError(f"stage must be observe, control or schedule, got {stage!r}")
    return ctx


def make_run(rng: np.random.Generator | int | None = None, *, batch: int = BATCH,
             agents: int = AGENTS, dim: int = 2, obstacles: int = 1, stage: str = "observe",
             steps: int = RUN_STEPS, dt: float = DT) -> list[StepContext]:
    """A synthetic run: ``steps`` consecutive contexts, ``dt`` apart.

    Each candidate's leader flies straight past the first obstacle (the
    leader's distance to it falls, then grows; it is passed part-way), mode 1
    takes over at a per-candidate time before the passage (never without
    obstacles: the leader has then passed from the start), and the agents'
    velocity error decays at a per-candidate rate, so settling metrics
    settle at different steps for different candidates.
    """
    rng = np.random.default_rng(rng)
    span = steps * dt
    direction = _unit(rng.normal(size=dim) * np.r_[1.0, 1.0, np.zeros(dim - 2) + 0.1][:dim])
    across = np.zeros(dim)
    across[0], across[1] = -direction[1], direction[0]
    across = _unit(across)
    speed = rng.uniform(6.0, 10.0, batch)
    closest = rng.uniform(0.3, 0.6, batch) * span
    lateral = rng.uniform(12.0, 18.0, batch)
    switch = rng.uniform(0.1, 0.3, batch) * span
    rate = rng.uniform(1.2, 4.0, batch)
    noise = rng.normal(0.0, 1.0, (batch, agents, dim))
    offsets = _ring(rng, batch, agents, dim)
    leader_v = speed[:, None] * direction
    centers = [np.zeros(dim), -40.0 * across + 5.0 * direction]
    radii = [5.0, 3.0]
    circles = [_circle(centers[i], radii[i]) for i in range(obstacles)] if obstacles <= 2 else \
        [_circle(centers[0], radii[0])] + [_circle(-40.0 * (i + 1) * across, 3.0)
                                           for i in range(obstacles - 1)]
    run, latched = [], np.zeros((batch, len(circles)), dtype=bool)
    for k in range(steps):
        t = k * dt
        leader_r = (leader_v * (t - closest)[:, None] + lateral[:, None] * across)
        decay = np.exp(-rate * t)[:, None, None]
        wobble = 1.0 + 0.05 * np.sin(t + np.arange(batch))[:, None, None]
        positions = leader_r[:, None, :] + offsets * wobble
        velocities = leader_v[:, None, :] + noise * decay
        for i, circle in enumerate(circles):
            latched[:, i] |= circle.passed(leader_r, leader_v)
        ctx = _context(k, t, positions, velocities, leader_r, leader_v, circles,
                       passed=latched.all(axis=1))
        if stage in ("observe", "control"):
            # without obstacles there is nothing to avoid: the first mode throughout
            ctx.mode = ((t >= switch) & bool(circles)).astype(np.int64)
        if stage == "observe":
            accel = -rate[:, None, None] * noise * decay
            ctx.acceleration = accel
            ctx.saturated = np.sqrt(np.sum(accel**2, axis=-1)) > 1.5
        run.append(ctx)
    return run


# -- the checker ------------------------------------------------------------------

def _default_registry():
    from .registry import registry

    return registry()


def _resolve_group(cls: type, group: str | None) -> str:
    found = [g for g, base in INTERFACES.items() if issubclass(cls, base)]
    if group is None:
        if not found:
            raise AssertionError(f"{cls.__name__} subclasses none of the interfaces "
                                 f"({', '.join(b.__name__ for b in INTERFACES.values())}); "
                                 "pass group= or derive from one")
        return found[0]
    if group not in INTERFACES:
        raise AssertionError(f"the conformance kit has no checks for group {group!r}; groups: "
                             f"{', '.join(INTERFACES)}")
    if not issubclass(cls, INTERFACES[group]):
        raise AssertionError(f"{cls.__name__} is checked as a {group} plug-in but does not subclass "
                             f"{INTERFACES[group].__name__}")
    return group


def _check_class(cls: type, group: str, report: ConformanceReport) -> None:
    name = cls.__name__
    if inspect.isabstract(cls):
        missing = ", ".join(sorted(getattr(cls, "__abstractmethods__", ())))
        raise AssertionError(f"{name} is abstract: it does not implement {missing}")
    declared = cls.params
    if not isinstance(declared, tuple) or not all(isinstance(p, Param) for p in declared):
        raise AssertionError(f"{name}.params must be a tuple of formation.params.Param, got "
                             f"{declared!r}")
    names = [p.name for p in declared]
    twice = sorted({n for n in names if names.count(n) > 1})
    if twice:
        raise AssertionError(f"{name}.params declares {', '.join(twice)} more than once")
    if group != "terms" and any(p.role == "gain" for p in declared):
        raise AssertionError(f"{name} declares gains ({', '.join(p.name for p in cls.gain_params())}) "
                             "but only controller terms get gains from the gain table")
    if group == "schedules":
        modes = cls.modes
        if (not isinstance(modes, tuple) or not modes or not all(isinstance(m, str) and m for m in modes)
                or len(set(modes)) != len(modes)):
            raise AssertionError(f"{name}.modes must be a non-empty tuple of unique mode names, "
                                 f"got {modes!r}")
    if group == "checks":
        if not isinstance(cls.reason, str) or not cls.reason.strip():
            raise AssertionError(f"{name}.reason must be a non-empty string (it is the failure "
                                 f"reported to users), got {cls.reason!r}")
    if group == "metrics":
        result = cls.result_name
        if not isinstance(result, str) or not result.isidentifier():
            raise AssertionError(f"{name}.result_name must be a non-empty identifier (the key of "
                                 f"its result), got {result!r}")
        settling = issubclass(cls, SettlingMetric)
        if settling and result != "settling_time":
            raise AssertionError(f"{name} is a SettlingMetric, so its result_name must be "
                                 f"'settling_time', got {result!r}")
        if not settling and result == "settling_time":
            raise AssertionError(f"{name}.result_name 'settling_time' is reserved for the "
                                 "settling metric (a SettlingMetric)")
        if cls.stops and not settling:
            raise AssertionError(f"{name}.stops is True but it is not a SettlingMetric")
        if cls.sense not in ("min", "max"):
            raise AssertionError(f"{name}.sense must be 'min' or 'max', got {cls.sense!r}")
        if not isinstance(cls.unit, str):
            raise AssertionError(f"{name}.unit must be a string, got {cls.unit!r}")
    report.checks.append("class")


def _configurations(cls: type, params) -> list[dict]:
    source = "params="
    if params is None:
        params = getattr(cls, "conformance_params", None)
        source = f"{cls.__name__}.conformance_params"
        if callable(params):
            params = params()
    if params is None:
        params, source = {}, "the defaults"
    configs = [params] if isinstance(params, Mapping) else list(params)
    if not configs or not all(isinstance(c, Mapping) for c in configs):
        raise AssertionError(f"{source} must be a dict of constructor arguments or a non-empty list "
                             f"of them, got {params!r}")
    required = [p.name for p in cls.params if p.required and p.role != "gain"]
    for config in configs:
        missing = [n for n in required if n not in config]
        if missing:
            raise AssertionError(f"{cls.__name__} has required parameter(s) {', '.join(missing)} "
                                 f"missing from {source}: pass params={{...}} to check_plugin or "
                                 "set a conformance_params class attribute")
    return [dict(c) for c in configs]


def _yaml_equal(a: Any, b: Any) -> bool:
    if isinstance(a, float) and isinstance(b, float) and math.isnan(a) and math.isnan(b):
        return True
    if isinstance(a, dict) and isinstance(b, dict):
        return a.keys() == b.keys() and all(_yaml_equal(a[k], b[k]) for k in a)
    if isinstance(a, (list, tuple)) and isinstance(b, (list, tuple)):
        return len(a) == len(b) and all(_yaml_equal(x, y) for x, y in zip(a, b))
    return type(a) is type(b) and a == b or (isinstance(a, (int, float)) and isinstance(b, (int, float))
                                              and not isinstance(a, bool) and not isinstance(b, bool)
                                              and a == b)


def _shape_words(shape: tuple, words: str) -> str:
    return f"{words} = {tuple(shape)}" if words else str(tuple(shape))


class _Checker:
    """Checks one class with one configuration; records passed checks in ``report``."""

    def __init__(self, cls, group, kwargs, rng, report):
        self.cls, self.group, self.kwargs, self.rng, self.report = cls, group, kwargs, rng, report
        self.name = cls.__name__
        self.where = f"params={kwargs!r}"
        self.instance = None

    # -- messages ---------------------------------------------------------------
    def fail(self, message: str) -> AssertionError:
        return AssertionError(f"{message} [{self.where}]")

    def passed(self, check: str) -> None:
        self.report.checks.append(f"{check} [{self.where}]")

    def call(self, method: str, *args):
        """Call ``instance.method``; a write into a read-only input becomes a clear failure."""
        try:
            return getattr(self.instance, method)(*args)
        except ValueError as exc:
            if "read-only" in str(exc):
                raise self.fail(f"{self.name}.{method} wrote into one of its input arrays (they are "
                                f"read-only here; a component must never mutate its inputs): "
                                f"{exc}") from exc
            raise

    def expect_array(self, value, method: str, what: str, shape: tuple, words: str = "",
                     dtype: str = "float", finite: bool = True) -> np.ndarray:
        label = f"{self.name}.{method}"
        if what:
            label += f" {what}"
        if not isinstance(value, np.ndarray):
            raise self.fail(f"{label} returned {type(value).__name__} but the contract is a numpy "
                            f"array of shape {_shape_words(shape, words)}")
        if value.shape != tuple(shape):
            raise self.fail(f"{label} returned shape {value.shape} but the contract is "
                            f"{_shape_words(shape, words)}")
        if dtype == "float" and value.dtype != np.float64:
            raise self.fail(f"{label} returned dtype {value.dtype} but the contract is float64")
        if dtype == "bool" and value.dtype != np.bool_:
            raise self.fail(f"{label} returned dtype {value.dtype} but the contract is bool")
        if dtype == "int" and not np.issubdtype(value.dtype, np.integer):
            raise self.fail(f"{label} returned dtype {value.dtype} but the contract is an integer "
                            "dtype (mode indices)")
        if dtype == "float" and finite and not np.all(np.isfinite(value)):
            bad = np.argwhere(~np.isfinite(value))[0]
            raise self.fail(f"{label} returned a non-finite value {value[tuple(bad)]!r} at index "
                            f"{tuple(int(i) for i in bad)} on valid input")
        return value

    def expect_same(self, batched, single, method: str, what: str, candidate: int, detail: str = ""):
        if not np.array_equal(batched, single, equal_nan=True):
            raise self.fail(f"{self.name}.{method} {what} for candidate {candidate} differs when "
                            f"simulated alone (batch of one) from its row of the batch of "
                            f"{BATCH}{detail}: batch {np.asarray(batched).tolist()!r} vs alone "
                            f"{np.asarray(single).tolist()!r}; candidates must not influence each "
                            "other and results must not depend on the batch size")

    # -- construction and parameters ----------------------------------------------
    def construct(self):
        try:
            self.instance = self.cls(**self.kwargs)
        except Exception as exc:
            raise self.fail(f"{self.name}(**{self.kwargs!r}) raised {type(exc).__name__}: {exc}; "
                            "the sample parameters must build an instance") from exc
        for p in self.cls.params:
            if p.role != "gain" and not hasattr(self.instance, p.name):
                raise self.fail(f"{self.name} instance has no attribute {p.name!r}: parameters must "
                                "be stored verbatim as attributes (did __init__ skip "
                                "Component.__init__?)")
        try:
            repr(self.instance)
        except Exception as exc:
            raise self.fail(f"repr() of a {self.name} raised {type(exc).__name__}: {exc}") from exc
        self.passed("construct")

    def round_trip(self):
        from .yamlio import load_text

        params = self.instance.get_params()
        if not isinstance(params, dict):
            raise self.fail(f"{self.name}.get_params returned {type(params).__name__}, expected dict")
        declared = [p.name for p in self.cls.params if p.role != "gain"]
        if sorted(params) != sorted(declared):
            raise self.fail(f"{self.name}.get_params returned keys {sorted(params)} but the declared "
                            f"(non-gain) parameters are {sorted(declared)}")
        try:
            again = self.cls(**params).get_params()
        except Exception as exc:
            raise self.fail(f"{self.name}(**get_params()) raised {type(exc).__name__}: {exc}; "
                            "get_params must return the arguments that rebuild the instance") from exc
        if not _yaml_equal(again, params):
            raise self.fail(f"{self.name}(**p).get_params() != p for p = {params!r}: got {again!r}")
        try:
            text = yaml.safe_dump(params, sort_keys=False)
        except yaml.YAMLError as exc:
            raise self.fail(f"{self.name}.get_params() {params!r} is not YAML-serialisable "
                            f"(yaml.safe_dump: {exc}); use plain float, int, bool, str, None, "
                            "list and dict") from exc
        loaded = load_text(text, "<conformance>") if params else {}
        if not _yaml_equal(dict(loaded or {}), params):
            raise self.fail(f"{self.name}.get_params() {params!r} does not survive YAML: dumped as "
                            f"{text!r}, loaded back as {dict(loaded or {})!r}")
        self.passed("parameters round-trip through YAML")

    def refuse(self, kwargs: dict, why: str, needle: str | None = None):
        try:
            self.cls(**kwargs)
        except PluginError as exc:
            if needle and needle not in str(exc):
                raise self.fail(f"{self.name}({why}) raised PluginError, but its message {str(exc)!r} "
                                f"does not name {needle!r}") from exc
            return
        except Exception as exc:
            raise self.fail(f"{self.name}({why}) raised {type(exc).__name__}: {exc}; expected "
                            "PluginError") from exc
        raise self.fail(f"{self.name}({why}) was accepted; expected PluginError")

    def bad_params(self):
        base = dict(self.kwargs)
        unknown = "no_such_parameter_xyz"
        self.refuse({**base, unknown: 1.0}, f"{unknown}=1.0, an unknown keyword", unknown)
        for p in self.cls.params:
            if p.role == "gain":
                self.refuse({**base, p.name: 1.0}, f"{p.name}=1.0, a gain (gains come from the gain "
                            "table, not the constructor)", p.name)
                continue
            if p.required:
                kwargs = {k: v for k, v in base.items() if k != p.name}
                self.refuse(kwargs, f"without the required parameter {p.name!r}", p.name)
            for value, why in self._bad_values(p):
                self.refuse({**base, p.name: value}, f"{p.name}={value!r}, {why}", p.name)
        self.passed("bad parameters refused with PluginError")

    @staticmethod
    def _bad_values(p: Param):
        if p.kind in ("float", "int") or p.role != "static":
            integer = p.kind == "int"
            if math.isfinite(p.lower):
                value = p.lower if p.lower_open else p.lower - 1
                yield (int(value) if integer else float(value)), f"outside {p.interval()}"
            if math.isfinite(p.upper):
                yield (int(p.upper) + 1 if integer else float(p.upper) + 1.0), f"outside {p.interval()}"
            yield "1.0", "a string where a number is expected"
        elif p.kind == "str" and p.choices:
            yield "no-such-choice", f"not one of {', '.join(p.choices)}"
        elif p.kind == "bool":
            yield "yes", "a string where true or false is expected"
        elif p.kind in ("vector", "vectors"):
            yield "not-a-list", "a string where a list is expected"

    # -- per-candidate parameter arrays ---------------------------------------------
    def sample(self, p: Param, base=None) -> np.ndarray:
        rng, lo, hi = self.rng, p.lower, p.upper

        def ok(values):
            low = values > lo if p.lower_open else values >= lo
            return bool(np.all(low & (values <= hi)))

        if base is not None and isinstance(base, (int, float)) and math.isfinite(base) and base != 0:
            values = float(base) * rng.uniform(0.8, 1.25, BATCH)
            if ok(values):
                return values
        if math.isfinite(lo) and math.isfinite(hi):
            values = rng.uniform(lo, hi, BATCH)
        elif math.isfinite(lo):
            values = lo + rng.uniform(0.1, 2.0, BATCH)
        elif math.isfinite(hi):
            values = hi - rng.uniform(0.1, 2.0, BATCH)
        else:
            values = rng.uniform(-2.0, 2.0, BATCH)
        if not ok(values):
            values = np.full(BATCH, float(base) if base is not None else lo)
        return values

    def param_arrays(self) -> dict[str, np.ndarray]:
        arrays = {p.name: self.sample(p, getattr(self.instance, p.name))
                  for p in self.cls.tunable_params()}
        arrays.update({p.name: self.sample(p) for p in self.cls.gain_params()})
        return arrays

    # -- running the group's checks -------------------------------------------------
    def run(self, dims):
        method = getattr(self, f"check_{self.group}")
        if self.group == "leaders":
            method()
            return
        with_context = self.group in ("terms", "checks", "schedules", "metrics")
        for dim in dims:
            self.check_dimensions(dim)
            for obstacles in (OBSTACLE_COUNTS if with_context else (None,)):
                outer = self.where
                self.where = f"{outer}, D={dim}" + (f", O={obstacles}" if with_context else "")
                try:
                    method(dim, obstacles)
                finally:
                    self.where = outer

    def check_dimensions(self, dim: int) -> None:
        """The sample parameters must suit the checked size (``Component.check_dimensions``)."""
        method = getattr(self.instance, "check_dimensions", None)
        if method is None:
            return
        try:
            method(AGENTS, dim)
        except ValueError as exc:
            raise self.fail(f"{self.name}.check_dimensions({AGENTS}, {dim}) refused the sample "
                            f"parameters ({exc}); give sample parameters sized for A = {AGENTS} "
                            f"agents in D = {dim}, or restrict the dimensions (dims=, "
                            "conformance_dims)") from exc

    # stateless, context-based groups share one driver
    def stateless(self, method: str, stage: str, dim: int, obstacles: int, extra, validate):
        """Call ``method(ctx, *extra)`` cold and frozen, check it, then candidate by candidate."""
        ctx = make_context(self.rng, dim=dim, obstacles=obstacles, stage=stage)
        snapshot = _snapshot_ctx(ctx)
        extra_copy = _copy_tree(extra)
        out = self.call(method, ctx, *extra)
        validate(out, ctx)
        self.no_mutation(method, ctx, snapshot, extra, extra_copy)
        self.passed(f"{method}: shapes, dtype, finite, no mutation")
        frozen = _clone_ctx(snapshot, warm=True)
        frozen_extra = _freeze_tree(_copy_tree(extra_copy))
        again = self.call(method, frozen, *frozen_extra)
        for a, b, what in _pairs(out, again):
            if not np.array_equal(a, b, equal_nan=True):
                raise self.fail(f"{self.name}.{method} {what} changed between two calls on the same "
                                "input (the second with read-only inputs); it must be a pure function "
                                "of its arguments")
        self.passed(f"{method}: read-only inputs, deterministic")
        for b in range(ctx.batch):
            alone = self.call(method, _slice_ctx(snapshot, b), *_slice_tree(extra_copy, b))
            for whole, single, what in _pairs(out, alone):
                self.expect_same(whole[b:b + 1], single, method, what, b)
        self.passed(f"{method}: batch equals one-by-one")
        return out

    def no_mutation(self, method, ctx, snapshot, extra, extra_copy):
        for key, before in snapshot.items():
            after = ctx.__dict__.get(key)
            if isinstance(before, np.ndarray) and not np.array_equal(before, after, equal_nan=True):
                raise self.fail(f"{self.name}.{method} mutated its input ctx.{key}; a component must "
                                "never write into the arrays it is given")
        fresh = _clone_ctx(snapshot)
        for key in _CTX_CACHED:
            if key in ctx.__dict__:
                expected = getattr(fresh, key)
                if not np.array_equal(ctx.__dict__[key], expected, equal_nan=True):
                    raise self.fail(f"{self.name}.{method} mutated the shared ctx.{key} (computed once "
                                    "and read by every term and check); never write into it")
        for what, before, after in _walk_pairs(extra_copy, extra):
            if not np.array_equal(before, after, equal_nan=True):
                raise self.fail(f"{self.name}.{method} mutated its input {what}; a component must "
                                "never write into the arrays it is given")

    def check_terms(self, dim, obstacles):
        batch, agents = BATCH, AGENTS

        def validate(out, ctx):
            self.expect_array(out, "acceleration", "", (batch, agents, dim), "(B, A, D)")

        self.stateless("acceleration", "control", dim, obstacles, (self.param_arrays(),), validate)

    def check_checks(self, dim, obstacles):
        def validate(out, ctx):
            self.expect_array(out, "failed", "", (BATCH,), "(B,)", dtype="bool")

        self.stateless("failed", "observe", dim, obstacles, (), validate)

    def check_limits(self, dim, obstacles):
        batch, agents = BATCH, AGENTS
        inst = self.instance
        accel = self.rng.normal(0.0, 1.0, (batch, agents, dim)) * \
            self.rng.choice([1e-3, 0.5, 3.0, 50.0], (batch, agents))[..., None]
        accel[0, 0] = 0.0
        velocities = self.rng.normal(0.0, 8.0, (batch, agents, dim))
        limited, saturated = self.pure("limit", (accel, velocities), 2)
        self.expect_array(limited, "limit", "acceleration", (batch, agents, dim), "(B, A, D)")
        self.expect_array(saturated, "limit", "saturated mask", (batch, agents), "(B, A)", dtype="bool")
        free = ~saturated
        if not np.array_equal(limited[free], accel[free]):
            raise self.fail(f"{self.name}.limit changed the command of agents it reports as not "
                            "saturated; an unsaturated command must pass unchanged")
        before, after = np.linalg.norm(accel, axis=-1), np.linalg.norm(limited, axis=-1)
        if np.any(after > before * (1.0 + 1e-12)):
            raise self.fail(f"{self.name}.limit increased a command norm ({before.max():g} -> "
                            f"{after.max():g}); a limit may only shrink commands")
        twice, _ = self.call("limit", limited, velocities)
        if not np.allclose(twice, limited, rtol=1e-12, atol=1e-15):
            raise self.fail(f"{self.name}.limit is not idempotent: limiting an already limited "
                            "command changed it further")
        cap = getattr(inst, "max_acceleration", None)
        if isinstance(cap, (int, float)) and not isinstance(cap, bool):
            if np.any(after > cap * (1.0 + 1e-12)):
                raise self.fail(f"{self.name}.limit returned a command of norm {after.max():g} above "
                                f"max_acceleration = {cap:g}")
            if np.any(saturated != (before > cap)):
                raise self.fail(f"{self.name}.limit saturated mask disagrees with |u| > "
                                f"max_acceleration = {cap:g}")
        self.passed("limit: shapes, clipping")
        speed = self.pure("limit_speed", (velocities,), 1)
        self.expect_array(speed, "limit_speed", "", (batch, agents, dim), "(B, A, D)")
        cap = getattr(inst, "max_speed", None)
        norms = np.linalg.norm(speed, axis=-1)
        if isinstance(cap, (int, float)) and not isinstance(cap, bool):
            if np.any(norms > cap * (1.0 + 1e-12)):
                raise self.fail(f"{self.name}.limit_speed returned a speed {norms.max():g} above "
                                f"max_speed = {cap:g}")
        if np.any(norms > np.linalg.norm(velocities, axis=-1) * (1.0 + 1e-12)):
            raise self.fail(f"{self.name}.limit_speed increased a speed; a limit may only shrink")
        self.passed("limit_speed: shapes, clipping")

    def pure(self, method: str, args: tuple, outputs: int):
        """Call an array-in, array-out method: no mutation, read-only, batch == one-by-one."""
        copies = [a.copy() for a in args]
        out = self.call(method, *args)
        if outputs > 1 and (not isinstance(out, tuple) or len(out) != outputs):
            raise self.fail(f"{self.name}.{method} must return a tuple of {outputs} arrays, got "
                            f"{type(out).__name__}")
        for i, (a, c) in enumerate(zip(args, copies)):
            if not np.array_equal(a, c, equal_nan=True):
                raise self.fail(f"{self.name}.{method} mutated its input argument {i}; a component "
                                "must never write into the arrays it is given")
        frozen = [_frozen(c) for c in copies]
        again = self.call(method, *frozen)
        for a, b, what in _pairs(out, again):
            if not np.array_equal(a, b, equal_nan=True):
                raise self.fail(f"{self.name}.{method} {what} changed between two calls on the same "
                                "input (the second with read-only inputs)")
        batch = copies[0].shape[0]
        for b in range(batch):
            alone = self.call(method, *[c[b:b + 1] for c in copies])
            for whole, single, what in _pairs(out, alone):
                self.expect_same(np.asarray(whole)[b:b + 1], single, method, what, b)
        return out

    def check_dynamics(self, dim, obstacles):
        batch, agents = BATCH, AGENTS
        rng = self.rng
        r = rng.normal(0.0, 10.0, (batch, agents, dim))
        v = rng.normal(0.0, 5.0, (batch, agents, dim))
        u = rng.normal(0.0, 1.5, (batch, agents, dim))
        dt = DT
        args = (r, v, u)
        copies = [a.copy() for a in args]
        out = self.call("step", r, v, u, dt)
        if not isinstance(out, tuple) or len(out) != 2:
            raise self.fail(f"{self.name}.step must return (positions, velocities), got "
                            f"{type(out).__name__}")
        for i, (a, c) in enumerate(zip(args, copies)):
            if not np.array_equal(a, c):
                raise self.fail(f"{self.name}.step mutated its input "
                                f"{('positions', 'velocities', 'acceleration')[i]}")
        for value, what in zip(out, ("positions", "velocities")):
            self.expect_array(value, "step", what, (batch, agents, dim), "(B, A, D)")
            for a, label in zip(args, ("positions", "velocities", "acceleration")):
                if np.shares_memory(value, a):
                    raise self.fail(f"{self.name}.step returned {what} sharing memory with its input "
                                    f"{label}; it must return new arrays")
        again = self.call("step", *[_frozen(c) for c in copies], dt)
        for a, b, what in _pairs(out, again):
            if not np.array_equal(a, b):
                raise self.fail(f"{self.name}.step {what} changed between two calls on the same input")
        for b in range(batch):
            alone = self.call("step", *[c[b:b + 1] for c in copies], dt)
            for whole, single, what in _pairs(out, alone):
                self.expect_same(whole[b:b + 1], single, "step", what, b)
        zero = np.zeros_like(u)
        rest_r, rest_v = self.call("step", r, np.zeros_like(v), zero, dt)
        if not (np.array_equal(rest_r, r) and np.array_equal(rest_v, np.zeros_like(v))):
            raise self.fail(f"{self.name}.step moved an agent at rest with zero input; rest must be "
                            "an equilibrium")
        if not getattr(self.instance, "conformance_dissipative", False):
            _, coast_v = self.call("step", r, v, zero, dt)
            if not np.allclose(coast_v, v, rtol=1e-12, atol=1e-12):
                raise self.fail(f"{self.name}.step changed the velocity with zero input (max change "
                                f"{np.max(np.abs(coast_v - v)):g} m/s); zero input must keep velocity "
                                "(a dissipative model sets conformance_dissipative = True)")
        self.passed("step: shapes, new arrays, rest and coasting")

    def check_obstacles(self, dim, obstacles):
        inst = self.instance
        radius = getattr(inst, "radius", None)
        if isinstance(radius, bool) or not isinstance(radius, (int, float)) or \
                not math.isfinite(radius) or radius < 0:
            raise self.fail(f"{self.name}.radius must be a finite number >= 0 (the engine reads it), "
                            f"got {radius!r}")
        rng, n = self.rng, AGENTS + 1
        points = rng.normal(0.0, 3.0 * max(radius, 1.0), (BATCH, n, dim))
        distance, direction = self.pure("measure", (points,), 2)
        self.expect_array(distance, "measure", "distance", (BATCH, n), "(B, N)")
        self.expect_array(direction, "measure", "direction", (BATCH, n, dim), "(B, N, D)")
        if np.any(distance < 0):
            raise self.fail(f"{self.name}.measure returned a negative distance {distance.min():g}")
        norms = np.linalg.norm(direction, axis=-1)
        if not np.allclose(norms, 1.0, rtol=0, atol=1e-9):
            worst = norms.flat[np.argmax(np.abs(norms - 1.0))]
            raise self.fail(f"{self.name}.measure returned a direction of norm {worst:g}; directions "
                            "must be unit vectors")
        step = 1e-3 * max(radius, 1.0)
        further, _ = self.call("measure", points + step * direction)
        if np.any(further < distance - 1e-9 * (1.0 + distance)):
            raise self.fail(f"{self.name}.measure direction points towards the core: a step of "
                            f"{step:g} m along it brought a point closer; it must point away")
        velocity = rng.normal(0.0, 5.0, (BATCH, dim))
        passed = self.pure("passed", (points[:, 0, :], velocity), 1)
        self.expect_array(passed, "passed", "", (BATCH,), "(B,)", dtype="bool")
        self.passed("measure and passed: shapes, unit directions")

    def check_leaders(self):
        times = [0.0, 0.1, 1.0, 7.3, 55.5, 1000.0] + [float(t) for t in self.rng.uniform(0.0, 200.0, 4)]
        first = self.call("state", 0.0, BATCH)
        if not isinstance(first, tuple) or len(first) != 2:
            raise self.fail(f"{self.name}.state must return (position, velocity), got "
                            f"{type(first).__name__}")
        shape = np.shape(first[0])
        dim = shape[-1] if len(shape) == 2 else None
        if dim not in (2, 3):
            raise self.fail(f"{self.name}.state(0.0, {BATCH}) returned position of shape {shape} but "
                            f"the contract is (batch, D) = ({BATCH}, D) with D = 2 or 3")
        kept = [np.array(a) for a in first]
        for t in times:
            single = None
            for batch in (1, BATCH):
                position, velocity = self.call("state", t, batch)
                self.expect_array(position, "state", f"position at t={t:g}", (batch, dim), "(batch, D)")
                self.expect_array(velocity, "state", f"velocity at t={t:g}", (batch, dim), "(batch, D)")
                for value, what in ((position, "position"), (velocity, "velocity")):
                    if not np.all(value == value[:1]):
                        raise self.fail(f"{self.name}.state({t:g}, {batch}) {what} rows differ; the "
                                        "leader is a function of time only")
                if single is None:
                    single = (position.copy(), velocity.copy())
                    continue
                for whole, alone, what in zip((position, velocity), single, ("position", "velocity")):
                    if not np.array_equal(whole[:1], alone):
                        raise self.fail(f"{self.name}.state({t:g}, {batch}) {what} differs from "
                                        f"state({t:g}, 1)")
            h = 1e-6
            ahead, _ = self.call("state", t + h, 1)
            slope = (ahead - single[0]) / h
            if not np.allclose(slope, single[1], rtol=1e-4, atol=1e-4):
                raise self.fail(f"{self.name}.state velocity {single[1][0].tolist()} at t={t:g} is not "
                                f"the derivative of its position ({slope[0].tolist()} by a forward "
                                f"difference)")
        for before, now, what in zip(kept, first, ("position", "velocity")):
            if not np.array_equal(before, now):
                raise self.fail(f"{self.name}.state returned a {what} array that later calls "
                                "modified; return new (or read-only) arrays")
        self.passed(f"state: shapes, D={dim}, rows equal, derivative")

    # -- stateful groups: a whole synthetic run ---------------------------------------
    def stateful_run(self, dim, obstacles, stage, step, outputs):
        """Drive a stateful component over a run batched, one-by-one and compacted.

        ``step(ctx, params, state)`` returns the per-step outputs (tuple of
        arrays); ``outputs`` validates them.
        """
        run = make_run(self.rng, dim=dim, obstacles=obstacles, stage=stage)
        params = self.param_arrays()
        params_copy = _copy_tree(params)
        frozen_params = _freeze_tree(_copy_tree(params))
        state = self.init_state(BATCH)
        singles = [self.init_state(1) for _ in range(BATCH)]
        half = len(run) // 2
        compact_keep = np.arange(BATCH) != 0
        compacted = None
        for k, ctx in enumerate(run):
            snapshot = _snapshot_ctx(ctx)
            frozen = _clone_ctx(snapshot, warm=True)
            out = step(frozen, frozen_params, state)
            outputs(out, BATCH)
            for key, before in snapshot.items():
                if isinstance(before, np.ndarray) and not np.array_equal(before, frozen.__dict__[key],
                                                                          equal_nan=True):
                    raise self.fail(f"{self.name} mutated its input ctx.{key}")
            for b in range(BATCH):
                alone = step(_slice_ctx(snapshot, b), _slice_tree(params_copy, b), singles[b])
                for whole, single, what in _pairs(out, alone):
                    self.expect_same(whole[b:b + 1], single, self.method, what, b,
                                     f" at step {k} of a synthetic run")
            if k == half:
                compacted = {key: value[compact_keep] for key, value in state.items()}
            if compacted is not None and k > half:
                sub = _clone_ctx(snapshot)
                sub = sub.subset(compact_keep)
                got = step(sub, {n: a[compact_keep] for n, a in params_copy.items()}, compacted)
                for whole, part, what in _pairs(out, got):
                    if not np.array_equal(whole[compact_keep], part, equal_nan=True):
                        raise self.fail(f"{self.name}.{self.method} {what} changed when the batch was "
                                        f"compacted (candidate 0 removed from the state arrays with "
                                        f"state[key][keep], as the engine does) at step {k}; every "
                                        "state array must be per-candidate along axis 0")
        self.passed(f"{self.method}: shapes over a run, batch equals one-by-one, compaction")

    def init_state(self, batch):
        state = self.call("init_state", batch)
        if not isinstance(state, dict):
            raise self.fail(f"{self.name}.init_state({batch}) returned {type(state).__name__}, "
                            "expected a dict of arrays")
        for key, value in state.items():
            if not isinstance(value, np.ndarray) or value.ndim == 0 or value.shape[0] != batch:
                raise self.fail(f"{self.name}.init_state({batch})[{key!r}] has shape "
                                f"{np.shape(value)}; every state array must lead with the batch "
                                f"({batch},...) so the engine can compact it")
            if not value.flags.writeable:
                raise self.fail(f"{self.name}.init_state({batch})[{key!r}] is read-only; state is "
                                "updated in place")
        return state

    def check_schedules(self, dim, obstacles):
        self.method = "select"
        n_modes = len(self.cls.modes)

        def step(ctx, params, state):
            out = self.call("select", ctx, params, state)
            return out

        def outputs(out, batch):
            self.expect_array(out, "select", "", (batch,), "(B,)", dtype="int")
            if np.any((out < 0) | (out >= n_modes)):
                raise self.fail(f"{self.name}.select returned mode {out.tolist()} outside "
                                f"range(len(modes)) = range({n_modes})")

        self.stateful_run(dim, obstacles, "schedule", step, outputs)

    def check_metrics(self, dim, obstacles):
        self.method = "update"
        settling = issubclass(self.cls, SettlingMetric)

        partial = settling and hasattr(self.instance, "partial")
        previous = []

        def step(ctx, params, state):
            result = self.call("update", ctx, params, state, DT)
            if result is not None:
                raise self.fail(f"{self.name}.update returned {result!r}; it updates state in place "
                                "and returns None")
            out = (self.call("value", state), self.call("done", state))
            if partial:
                out += (self.call("partial", state),)
            return out

        def outputs(out, batch):
            value, done = out[:2]
            self.expect_array(value, "value", "", (batch,), "(B,)", finite=False)
            self.expect_array(done, "done", "", (batch,), "(B,)", dtype="bool")
            if partial:
                so_far = self.expect_array(out[2], "partial", "", (batch,), "(B,)")
                if previous and np.any(so_far < previous[-1]):
                    raise self.fail(f"{self.name}.partial decreased during a run ({previous[-1].tolist()} "
                                    f"-> {so_far.tolist()}); the settling time so far never decreases")
                previous.append(so_far.copy())

        self.stateful_run(dim, obstacles, "observe", step, outputs)
        if settling:
            ctx = make_context(self.rng, dim=dim, obstacles=obstacles)
            args = (ctx.positions, ctx.velocities, ctx.leader_position, ctx.leader_velocity)
            error = self.pure("error", args, 1)
            self.expect_array(error, "error", "", (BATCH,), "(B,)")
            self.passed("error: shape, finite")


# -- context helpers ------------------------------------------------------------------

def _unit(v: np.ndarray) -> np.ndarray:
    return v / np.linalg.norm(v)


def _ring(rng, batch, agents, dim):
    radius = max(3.0, 3.0 * agents / (2.0 * np.pi))
    angle = 2.0 * np.pi * np.arange(agents) / agents + rng.uniform(-0.15, 0.15, (batch, agents))
    offsets = np.zeros((batch, agents, dim))
    offsets[..., 0] = radius * np.cos(angle)
    offsets[..., 1] = radius * np.sin(angle)
    if dim > 2:
        offsets[..., 2:] = rng.uniform(-1.0, 1.0, (batch, agents, dim - 2))
    return offsets


def _circle(center, radius):
    from formation.plugins.obstacles import Circle

    return Circle(center=[float(c) for c in center], radius=float(radius))


def _circles(rng, positions, leader_r, count):
    circles = []
    points = np.concatenate([positions.reshape(-1, positions.shape[-1]), leader_r], axis=0)
    dim = positions.shape[-1]
    while len(circles) < count:
        center = rng.uniform(-45.0, 45.0, dim)
        radius = rng.uniform(2.0, 8.0)
        if np.min(np.linalg.norm(points[:, :2] - center[:2], axis=-1)) > radius + 2.0:
            circles.append(_circle(center, radius))
    return circles


def _context(step, t, positions, velocities, leader_r, leader_v, circles, passed):
    batch, agents, dim = positions.shape
    if circles:
        measured = [c.measure(positions) for c in circles]
        distance = np.stack([m[0] for m in measured], axis=1)
        direction = np.stack([m[1] for m in measured], axis=1)
        leader_distance = np.min([c.measure(leader_r[:, None, :])[0][:, 0] for c in circles], axis=0)
        radii = np.array([c.radius for c in circles], dtype=np.float64)
    else:
        distance = np.zeros((batch, 0, agents))
        direction = np.zeros((batch, 0, agents, dim))
        leader_distance = np.full(batch, np.inf)
        radii = np.zeros(0)
        passed = np.ones(batch, dtype=bool)
    return StepContext(step, float(t), positions, velocities, leader_r, leader_v, distance,
                       direction, radii, leader_distance, np.asarray(passed, dtype=bool))


def _snapshot_ctx(ctx: StepContext) -> dict:
    """Copies of the constructor fields and late fields of a context."""
    out = {}
    for key in (*_CTX_FIELDS, *_CTX_LATE):
        value = ctx.__dict__.get(key)
        out[key] = value.copy() if isinstance(value, np.ndarray) else value
    return out


def _clone_ctx(snapshot: dict, warm: bool = False) -> StepContext:
    """A fresh context from a snapshot; ``warm``: caches computed and everything read-only."""
    ctx = StepContext(*[_copy(snapshot[k]) for k in _CTX_FIELDS])
    for key in _CTX_LATE:
        setattr(ctx, key, _copy(snapshot[key]))
    if warm:
        for key in _CTX_CACHED:
            getattr(ctx, key)
        for value in ctx.__dict__.values():
            if isinstance(value, np.ndarray):
                value.setflags(write=False)
    return ctx


def _slice_ctx(snapshot: dict, b: int) -> StepContext:
    sliced = {}
    for key, value in snapshot.items():
        if isinstance(value, np.ndarray) and key not in StepContext.shared:
            value = value[b:b + 1].copy()
        sliced[key] = value
    return _clone_ctx(sliced)


def _copy(value):
    return value.copy() if isinstance(value, np.ndarray) else value


def _frozen(array: np.ndarray) -> np.ndarray:
    array = array.copy()
    array.setflags(write=False)
    return array


def _copy_tree(value):
    if isinstance(value, np.ndarray):
        return value.copy()
    if isinstance(value, dict):
        return {k: _copy_tree(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return type(value)(_copy_tree(v) for v in value)
    return value


def _freeze_tree(value):
    if isinstance(value, np.ndarray):
        value.setflags(write=False)
    elif isinstance(value, dict):
        for v in value.values():
            _freeze_tree(v)
    elif isinstance(value, (list, tuple)):
        for v in value:
            _freeze_tree(v)
    return value


def _slice_tree(value, b: int):
    if isinstance(value, np.ndarray):
        return value[b:b + 1].copy()
    if isinstance(value, dict):
        return {k: _slice_tree(v, b) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return type(value)(_slice_tree(v, b) for v in value)
    return value


def _walk_pairs(before, after, path="params"):
    """``(label, before, after)`` for every array of a nested argument (a tuple of arguments)."""
    if isinstance(before, tuple) and path == "params":
        for x, y in zip(before, after):
            yield from _walk_pairs(x, y, "params")
    elif isinstance(before, np.ndarray):
        yield path, before, after
    elif isinstance(before, dict):
        for k in before:
            yield from _walk_pairs(before[k], after[k], f"{path}[{k!r}]")
    elif isinstance(before, (list, tuple)):
        for i, (x, y) in enumerate(zip(before, after)):
            yield from _walk_pairs(x, y, f"{path}[{i}]")


def _pairs(a, b):
    """Matching outputs of two calls, labelled, as (a_i, b_i, label)."""
    if isinstance(a, tuple):
        labels = ("output 0", "output 1", "output 2", "output 3")
        return [(np.asarray(x), np.asarray(y), labels[i]) for i, (x, y) in enumerate(zip(a, b))]
    return [(np.asarray(a), np.asarray(b), "output")]
