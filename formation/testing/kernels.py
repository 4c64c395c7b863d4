"""Kernel conformance: every kernel of a component against the numpy method it mirrors.

A component that declares ``kernels`` (:mod:`formation.kernels`) promises
that the compiled backend, which runs the kernels, gives what the numpy
backend, which runs the numpy methods, gives. :func:`check_kernels` holds it
to that: it imports each kernel, calls it from Python (numba compiles it on
its own) on random step contexts in 2-D and 3-D, with 0, 1 and 2 obstacles
and several seeds, exactly as the generated step loop
(:mod:`formation.fast.generate`) calls it, and compares the results with the
numpy method's on the same context:

``terms``
    ``prepare`` (if any), then ``accelerate`` for each agent, against
    ``acceleration(ctx, params)``, on random and crowded contexts; a
    :class:`~formation.interfaces.StatefulTerm`'s over a sequence of steps
    (a synthetic run, random steps), its ``state`` kept from step to step,
    against ``acceleration(ctx, params, state, dt)``.
``dynamics``
    ``start`` (if any), then ``step`` over a few consecutive steps, against
    ``step(r, v, u, dt, params)`` (each step from the numpy method's state).
``limits``
    ``limit`` per agent (command and saturation) against ``limit``, and
    ``limit_speed`` against ``limit_speed``, on commands and velocities
    scaled so that some are clipped.
``obstacles``
    ``measure`` on random points at a random time against ``measure``,
    ``radius`` against ``radius_of``, and the passage the loop computes
    (the ``passed`` kernel, else ``measure``'s direction . velocity > 0)
    against ``passed``, each candidate with its own tunables.
``schedules``
    ``select`` over a sequence of steps (a synthetic run, and random
    steps), its ``state`` kept from step to step, against ``select`` with
    the numpy state.
``leaders``
    ``state`` at random times (on the time step's grid and off it, past
    the end of a path) against ``state(t, 1)``.
``checks``
    ``failed`` against ``failed(ctx)`` on random, crowded (thresholds
    crossed) and non-finite contexts.
``metrics``
    ``start`` (if any), then ``update`` over a sequence of steps; after
    every step ``value`` (a settling metric's: where numpy's ``done``; and
    its ``done`` and ``partial``) against the numpy ``init_state`` /
    ``update`` / ``value`` / ``done`` / ``partial``.

What a kernel reads (:data:`formation.kernels.READS`) is given as the loop
gives it: the candidate's rows of the context, ``closest_pair_distance`` and
``min_clearance`` computed from them as the loop computes them, the
component's own ``state`` (zero at the start) and ``scratch`` (``nan`` at
the start: working memory has no meaning kept), and the loop's power and
summation workspaces. A name its description cannot read is refused (the
compiled backend refuses it too); the filter's record (``filter_*``,
``barrier``), which exists only in scenarios with a safety filter, is drawn
at random when a kernel reads it. Inputs must come back unchanged.

By default every result must be bit-identical (``np.array_equal``, ``nan``
where numpy has ``nan``): the built-ins are. Give ``rtol`` (a third party's
kernels: :data:`THIRD_PARTY_RTOL`) to accept ``|kernel - numpy| <= atol +
rtol * max(|kernel|, |numpy|)``; masks, modes and decisions are always
compared exactly. A failure is an :class:`AssertionError` naming the
component, the kernel (role and import path), the numpy method, the
context (seed, dimension, obstacles, variant, step, candidate, agent) and
the largest difference.

A component without kernels, a subclass that overrides a mirrored numpy
method without kernels of its own, and an option its ``kernel_pack``
refuses (:class:`~formation.kernels.NoKernel`) run on numpy: they are
skipped and listed in the report's ``skipped``. Kernels the compiled
backend could not use (a wrong description, an unreadable name, a missing
role, a kernel that does not import, a term without exactly one gain) fail.

Example::

    import formation.testing

    def test_my_term_kernel_matches_numpy():
        formation.testing.check_kernels(MyTerm(reach=12.0), rtol=1e-12)
"""

from __future__ import annotations

import importlib
import math
from dataclasses import dataclass, field
from typing import Mapping, Sequence

import numpy as np

from ..errors import PluginError
from ..interfaces import SettlingMetric, StatefulTerm, StepContext
from ..kernels import (CheckKernels, DynamicsKernels, Layout, LeaderKernels, LimitsKernels,
                       MetricKernels, NoKernel, ObstacleKernels, Packed, ScheduleKernels,
                       SettlingKernels, TermKernels, resolve)
from .checker import sample_values
from .classes import configurations, dims_of, resolve_group
from .config import AGENTS, BATCH, DT, OBSTACLE_COUNTS, RUN_STEPS
from .contexts import make_context, make_crowded_context, make_run
from .report import ConformanceReport

__all__ = ["check_kernels", "check_plugin_kernels", "check_registered_kernels",
           "registered_kernel_plugins", "KernelReport", "KERNEL_SEEDS", "THIRD_PARTY_RTOL",
           "KERNEL_GROUPS"]

KERNEL_SEEDS = (0, 1, 2)
"""Seeds of the random contexts of every kernel check."""
THIRD_PARTY_RTOL = 1e-12
"""The relative tolerance a third party's kernels are usually held to."""

#: group -> the kernel description its interface uses (metrics: SettlingKernels for a
#: settling metric)
KERNEL_GROUPS = {"terms": TermKernels, "dynamics": DynamicsKernels, "schedules": ScheduleKernels,
                 "leaders": LeaderKernels, "obstacles": ObstacleKernels, "limits": LimitsKernels,
                 "checks": CheckKernels, "metrics": MetricKernels}

#: random steps of a sequence of independent contexts (schedules, metrics)
RANDOM_STEPS = 20
#: consecutive steps of a dynamics check
DYNAMICS_STEPS = 5
#: points measured per candidate by an obstacle check
POINTS = 24
_FILTER = ("filter_active", "filter_change", "filter_infeasibility", "barrier")
_AXES = "xyz"


@dataclass
class KernelReport(ConformanceReport):
    """What :func:`check_kernels` checked (it raises on the first disagreement).

    Attributes
    ----------
    skipped : list of str
        What runs on numpy and was therefore not compared, and why.
    """

    skipped: list = field(default_factory=list)

    def __str__(self) -> str:
        text = (f"{self.cls.__name__} ({self.group}): {len(self.checks)} kernel comparisons passed "
                f"over {len(self.configurations)} configuration(s)")
        return text + (f", {len(self.skipped)} skipped" if self.skipped else "")


# -- entry points ---------------------------------------------------------------------

def check_kernels(component, group: str | None = None, *, rtol: float | None = None,
                  atol: float = 0.0, seeds: Sequence[int] = KERNEL_SEEDS,
                  dims: Sequence[int] | None = None,
                  report: KernelReport | None = None) -> KernelReport:
    """Compare every kernel of ``component`` with the numpy method it mirrors.

    Parameters
    ----------
    component
        A plug-in instance (any group but filters and optimisers).
    group : str, optional
        Registry group; inferred from the interface when omitted.
    rtol, atol : float, optional
        Accept ``|kernel - numpy| <= atol + rtol * max(|kernel|, |numpy|)``;
        without ``rtol`` every result must be bit-identical.
    seeds : sequence of int
        Seeds of the random contexts.
    dims : sequence of int, optional
        Dimensions to check; defaults to ``conformance_dims``, else the
        dimension of the component's vector parameters, else 2 and 3.
    report : KernelReport, optional
        Append to this report.

    Returns
    -------
    KernelReport

    Raises
    ------
    AssertionError
        On the first disagreement, naming the component, kernel, context and
        the largest difference.
    """
    if isinstance(component, type):
        raise TypeError(f"check_kernels expects an instance, got the class {component.__name__}; "
                        "use check_plugin_kernels for a class and its sample parameters")
    cls = type(component)
    group = resolve_group(cls, group)
    if group not in KERNEL_GROUPS:
        raise AssertionError(f"the kernel checks cover {', '.join(KERNEL_GROUPS)}, not {group!r}")
    if rtol is not None and not rtol >= 0.0:
        raise ValueError(f"rtol must be >= 0 or None, got {rtol!r}")
    report = report if report is not None else KernelReport(cls, group)
    params = component.get_params()
    report.configurations.append(dict(params))
    if dims is None:
        dims = getattr(cls, "conformance_dims", None)
    if dims is None:
        dims = dims_of(cls, params)
    _KernelChecker(component, group, rtol, atol, tuple(seeds), tuple(dims), report).run()
    return report


def check_plugin_kernels(cls: type, group: str | None = None,
                         params: Mapping | Sequence[Mapping] | None = None, *,
                         rtol: float | None = None, atol: float = 0.0,
                         seeds: Sequence[int] = KERNEL_SEEDS,
                         dims: Sequence[int] | None = None) -> KernelReport:
    """:func:`check_kernels` on an instance of ``cls`` for each configuration.

    ``params`` as for :func:`~formation.testing.check_plugin` (defaults to
    ``cls.conformance_params``, else ``{}``).
    """
    if not isinstance(cls, type):
        raise TypeError(f"check_plugin_kernels expects a class, got {cls!r}")
    group = resolve_group(cls, group)
    report = KernelReport(cls, group)
    for kwargs in configurations(cls, params):
        try:
            component = cls(**kwargs)
        except Exception as exc:
            raise AssertionError(f"{cls.__name__}(**{kwargs!r}) raised {type(exc).__name__}: "
                                 f"{exc}; the sample parameters must build an instance") from exc
        check_kernels(component, group, rtol=rtol, atol=atol, seeds=seeds, dims=dims,
                      report=report)
    return report


def registered_kernel_plugins(group: str | None = None, registry=None) -> list[tuple[str, str]]:
    """(group, name) of every registered plug-in of a kernel-checked group that declares kernels."""
    from .suite import registered_plugins

    registry = registry or _default_registry()
    groups = [group] if group is not None else list(KERNEL_GROUPS)
    out = []
    for g, n in registered_plugins(None, registry, exclude=()):
        if g not in groups or g not in KERNEL_GROUPS:
            continue
        try:
            cls = registry.get(g, n)
        except PluginError:
            out.append((g, n))             # fails to load: check_registered_kernels says so
            continue
        if getattr(cls, "kernels", None) is not None:
            out.append((g, n))
    return out


def check_registered_kernels(group: str | None = None, name: str | None = None, *, registry=None,
                             rtol: float | None = None, atol: float = 0.0,
                             seeds: Sequence[int] = KERNEL_SEEDS) -> dict:
    """:func:`check_plugin_kernels` on every registered plug-in that declares kernels.

    Each is checked with its class's ``conformance_params``; every one is
    checked even when an earlier one fails, then the failures are raised
    together.

    Returns
    -------
    dict of (group, name) to KernelReport
    """
    registry = registry or _default_registry()
    targets = registered_kernel_plugins(group, registry)
    if name is not None:
        targets = [(g, n) for g, n in targets if n == name]
        if not targets:
            where = f"group {group!r}" if group else "any group"
            raise AssertionError(f"no plug-in named {name!r} with kernels is registered in {where}")
    reports, failures = {}, []
    entries = {(e.group, e.name): e for g in {g for g, _ in targets} for e in registry.entries(g)}
    for g, n in targets:
        entry = entries[(g, n)]
        try:
            reports[(g, n)] = check_plugin_kernels(registry.get(g, n), g, rtol=rtol, atol=atol,
                                                   seeds=seeds)
        except (AssertionError, PluginError) as exc:
            failures.append(f"{g}:{n} (distribution {entry.distribution!r}, {entry.value}): {exc}")
    if failures:
        raise AssertionError(f"{len(failures)} of {len(targets)} plug-in(s) have kernels that "
                             "disagree with their numpy methods:\n" + "\n".join(failures))
    return reports


def _default_registry():
    from ..registry import registry

    return registry()


# -- what a kernel reads ----------------------------------------------------------------

def closest_pair_distance(positions: np.ndarray) -> float:
    """The closest pair's distance of one candidate's (A, D) positions, as the loop computes it:
    ``sqrt`` of the least ``0.0 + x_0^2 + x_1^2 (+ x_2^2)`` over pairs, ``nan`` if any is."""
    positions = np.asarray(positions, dtype=np.float64)
    upper_i, upper_j = np.triu_indices(positions.shape[0], k=1)
    difference = positions[upper_i] - positions[upper_j]
    squares = np.zeros(len(upper_i))
    for d in range(positions.shape[1]):            # in axis order, as the loop adds them
        squares = squares + difference[:, d] * difference[:, d]
    return float(np.sqrt(_nan_min(squares)))


def min_clearance(distance: np.ndarray, radius: np.ndarray) -> float:
    """The least ``distance - radius`` of one candidate's (O, A) distances, as the loop computes
    it (``inf`` without obstacles, ``nan`` if any is)."""
    distance = np.asarray(distance, dtype=np.float64)
    return _nan_min((distance - np.asarray(radius, dtype=np.float64)[:, None]).reshape(-1))


def _nan_min(values: np.ndarray) -> float:
    """``inf`` folded with ``nan_min`` over ``values``: nan if any is nan."""
    if values.size == 0:
        return math.inf
    if np.isnan(values).any():
        return math.nan
    return float(min(math.inf, values.min()))


class _Own:
    """A candidate's own memory: ``state`` (zero at the start) and ``scratch`` (``nan``)."""

    def __init__(self, packed: Packed):
        self.state = np.zeros(packed.state)
        self.scratch = np.full(packed.scratch, np.nan)
        self.arrays = (self.state, self.scratch)


class _Workspaces:
    """The loop's power and summation workspaces for a layout."""

    def __init__(self, layout: Layout):
        from ..fast.atomics import power_workspace
        from ..kernels.npmath import power_loop

        self.power = power_workspace(power_loop(), layout.agents * max(layout.obstacles,
                                                                       layout.agents))
        self.sum = (np.zeros((3, 64), dtype=np.int64), np.zeros(64))


def _row(array, b, dtype=np.float64):
    """A writable, contiguous copy of candidate ``b``'s row (the kernel's own buffer)."""
    return np.array(np.asarray(array)[b], dtype=dtype, order="C", copy=True)


def _reads(names, ctx: StepContext, b: int, own: _Own, work: _Workspaces, dt: float) -> list:
    """The values of ``names`` for candidate ``b`` of ``ctx``, as the loop passes them."""
    values = []
    for name in names:
        if name == "t":
            value = float(ctx.t)
        elif name == "dt":
            value = float(dt)
        elif name in ("positions", "velocities", "leader_position", "leader_velocity",
                      "obstacle_distance", "obstacle_direction", "acceleration"):
            value = _row(getattr(ctx, name), b)
        elif name == "obstacle_radius":
            value = _row(ctx.obstacle_radius, b)
        elif name == "leader_obstacle_distance":
            value = float(ctx.leader_obstacle_distance[b])
        elif name == "leader_passed":
            value = bool(ctx.leader_passed[b])
        elif name == "mode":
            value = int(ctx.mode[b])
        elif name == "saturated":
            value = _row(ctx.saturated, b, np.bool_)
        elif name == "closest_pair_distance":
            value = closest_pair_distance(np.asarray(ctx.positions[b]))
        elif name == "min_clearance":
            value = min_clearance(np.asarray(ctx.obstacle_distance[b]), ctx.obstacle_radius[b])
        elif name == "state":
            value = own.state
        elif name == "scratch":
            value = own.scratch
        elif name == "power_workspace":
            value = work.power
        elif name == "sum_workspace":
            value = work.sum
        elif name == "filter_active":
            value = _row(ctx.filter_active, b).astype(np.float64)
        elif name in ("filter_change", "filter_infeasibility"):
            value = _row(getattr(ctx, name), b)
        elif name == "barrier":
            value = float(ctx.barrier[b])
        else:  # pragma: no cover - resolve() refuses unknown names first
            raise KeyError(name)
        values.append(value)
    return values


def add_filter_record(ctx: StepContext, rng: np.random.Generator) -> StepContext:
    """A random record of a safety filter on ``ctx`` (``filter_*``, ``barrier``), as the engine
    records one: active agents with a positive change, some infeasible, a barrier per candidate."""
    batch, agents = ctx.positions.shape[:2]
    active = rng.random((batch, agents)) < 0.4
    ctx.filter_active = active
    ctx.filter_change = np.where(active, rng.uniform(0.0, 2.0, (batch, agents)), 0.0)
    ctx.filter_infeasibility = np.where(rng.random((batch, agents)) < 0.2,
                                        rng.uniform(0.0, 1.0, (batch, agents)), 0.0)
    ctx.barrier = rng.uniform(-1.0, 5.0, batch)
    return ctx


# -- comparing ----------------------------------------------------------------------------

def _words(index, axes) -> str:
    parts = []
    for value, axis in zip(index, axes):
        parts.append(f"axis {_AXES[value]}" if axis == "axis" else f"{axis} {value}")
    return ", ".join(parts)


def _disagreement(got: np.ndarray, expected: np.ndarray, rtol, atol):
    """(mask of disagreeing values, largest difference, largest relative difference), or None."""
    got, expected = np.asarray(got), np.asarray(expected)
    if expected.dtype.kind in "biu" or got.dtype.kind in "biu":
        bad = got.astype(np.float64) != expected.astype(np.float64)
    else:
        got, expected = got.astype(np.float64), expected.astype(np.float64)
        same = (got == expected) | (np.isnan(got) & np.isnan(expected))
        if rtol is None:
            bad = ~same
        else:
            finite = np.isfinite(got) & np.isfinite(expected)
            with np.errstate(invalid="ignore"):
                close = finite & (np.abs(got - expected)
                                  <= atol + rtol * np.maximum(np.abs(got), np.abs(expected)))
            bad = ~(same | close)
    if not bad.any():
        return None
    g, e = got.astype(np.float64), expected.astype(np.float64)
    with np.errstate(invalid="ignore", divide="ignore", over="ignore"):
        diff = np.abs(g - e)
        scale = np.maximum(np.abs(g), np.abs(e))
        rel = np.where(scale > 0, diff / np.where(scale > 0, scale, 1.0), 0.0)
    finite = bad & np.isfinite(diff)
    largest = float(np.max(diff[finite])) if finite.any() else math.inf
    relative = float(np.max(rel[finite])) if finite.any() else math.inf
    return bad, largest, relative


class _KernelChecker:
    """Checks the kernels of one component (one configuration) in every context."""

    def __init__(self, component, group, rtol, atol, seeds, dims, report):
        self.component, self.group, self.rtol, self.atol = component, group, rtol, atol
        self.seeds, self.dims, self.report = seeds, dims, report
        self.cls = type(component)
        self.name = self.cls.__name__
        self.label = f"params={component.get_params()!r}"
        self.settling = group == "metrics" and isinstance(component, SettlingMetric)
        self.expected = SettlingKernels if self.settling else KERNEL_GROUPS[group]
        self.where = self.label

    # -- messages ---------------------------------------------------------------------
    def fail(self, message: str) -> AssertionError:
        return AssertionError(f"{message} [{self.where}]")

    def skip(self, why: str) -> None:
        self.report.skipped.append(f"{self.name}: {why} [{self.where}]")

    def passed(self, what: str) -> None:
        self.report.checks.append(f"{what} [{self.where}]")

    def kernel_name(self, role: str) -> str:
        """``Name kernel 'role' (path)``; for a chain ``a+b``, every kernel of it."""
        roles = [r for r in role.split("+") if r in self.paths]
        if len(roles) == 1:
            return f"{self.name} kernel {roles[0]!r} ({self.paths[roles[0]]})"
        return (f"{self.name} kernels {', '.join(map(repr, roles))} "
                f"({', '.join(self.paths[r] for r in roles)})")

    def argument(self, role: str, position: int) -> str:
        """The name of argument ``position`` of kernel ``role``, as the contract lists them."""
        names = list(_SIGNATURES.get(role, ()))
        if role in ("accelerate", "select", "failed", "update"):
            names += list(self.spec.reads)
        elif role == "prepare":
            names += list(self.spec.prepare_reads)
        return repr(names[position]) if position < len(names) else str(position)

    # -- set-up -------------------------------------------------------------------------
    def run(self) -> None:
        spec = getattr(self.cls, "kernels", None)
        if spec is None:
            self.skip("no kernels (it runs on numpy)")
            return
        if not isinstance(spec, self.expected):
            raise self.fail(f"{self.name}.kernels is a {type(spec).__name__}, but a "
                            f"{'settling metric' if self.settling else self.group[:-1]}'s kernels "
                            f"are described by {self.expected.__name__}; the compiled backend "
                            "cannot use them")
        overridden = _overridden(self.cls, spec)
        if overridden:
            self.skip(f"overrides {overridden}() of the class that declares its kernels, without "
                      "kernels of its own (it runs on numpy)")
            return
        self.spec = spec
        self.paths = spec.paths()
        if self.group == "terms" and len(self.cls.gain_params()) != 1:
            raise self.fail(f"{self.name} declares kernels but {len(self.cls.gain_params())} "
                            "gains; a term's accelerate kernel takes exactly one gain, so the "
                            "compiled backend cannot use them")
        self.functions = {role: self._import(role, path) for role, path in self.paths.items()}
        getattr(self, f"check_{self.group}")()

    def _import(self, role, path):
        module, _, function = str(path).partition(":")
        try:
            return getattr(importlib.import_module(module), function)
        except Exception as exc:
            raise self.fail(f"{self.name}.kernels names {role}={path!r}, which does not import "
                            f"({type(exc).__name__}: {exc}); expected 'package.module:function'") \
                from exc

    def pack(self, layout: Layout) -> Packed | None:
        """The packed numbers for ``layout``, or None (skipped) when kernel_pack refuses it."""
        try:
            self.component.kernel_pack(layout)
        except NoKernel as exc:
            self.skip(f"kernel_pack refuses {layout}: {exc} (it runs on numpy)")
            return None
        except Exception as exc:
            raise self.fail(f"{self.name}.kernel_pack({layout}) raised {type(exc).__name__}: "
                            f"{exc}; raise formation.kernels.NoKernel for what the kernels do "
                            "not cover") from exc
        try:
            _, packed = resolve(self.component, self.expected, layout)
        except NoKernel as exc:
            raise self.fail(f"the compiled backend cannot use {self.name}'s kernels: "
                            f"{exc}") from exc
        return packed

    def contexts(self, seed):
        """(dim, obstacles) pairs, with ``where`` set for each."""
        for dim in self.dims:
            for obstacles in OBSTACLE_COUNTS:
                self.where = f"{self.label}, seed={seed}, D={dim}, O={obstacles}"
                yield dim, obstacles

    # -- calling ------------------------------------------------------------------------
    def call(self, role: str, *args, writes: Sequence = ()):
        """Call kernel ``role``; its array arguments but ``writes`` must come back unchanged."""
        own = {id(w) for w in writes}
        before = [a.tobytes() if isinstance(a, np.ndarray) and id(a) not in own else None
                  for a in args]
        try:
            result = self.functions[role](*args)
        except Exception as exc:
            text = str(exc)
            text = text if len(text) < 1500 else text[:1500] + " ..."
            raise self.fail(f"{self.kernel_name(role)} raised {type(exc).__name__}: "
                            f"{text}") from exc
        for position, (arg, copy) in enumerate(zip(args, before)):
            if copy is not None and arg.tobytes() != copy:
                raise self.fail(f"{self.kernel_name(role)} wrote into its argument "
                                f"{self.argument(role, position)} (shape {arg.shape}); a kernel "
                                "may write only its state, scratch and outputs")
        return result

    def vector(self, role: str, result, size: int, what: str):
        """A kernel's tuple result, checked for length, as a float array."""
        if not isinstance(result, tuple) or len(result) != size:
            raise self.fail(f"{self.kernel_name(role)} returned {result!r}; the contract is "
                            f"a tuple of {size} ({what})")
        return result

    def compare(self, role: str, got, expected, method: str, axes: Sequence[str],
                detail: str = "") -> None:
        """Kernel results ``got`` must equal (or be within tolerance of) ``expected``."""
        got, expected = np.asarray(got), np.asarray(expected)
        if got.shape != expected.shape:
            raise self.fail(f"{self.kernel_name(role)} gave shape {got.shape}, {method} "
                            f"{expected.shape}{detail}")
        found = _disagreement(got, expected, self.rtol, self.atol)
        if found is None:
            self.passed(f"{role} vs {method}{detail}")
            return
        bad, largest, relative = found
        first = tuple(int(i) for i in np.argwhere(bad)[0]) if bad.ndim else ()
        exact = expected.dtype.kind in "biu" or got.dtype.kind in "biu"
        rule = ("must agree exactly" if exact else "bit-identical results are required"
                if self.rtol is None else f"tolerance rtol={self.rtol:g}, atol={self.atol:g}")
        raise self.fail(
            f"{self.kernel_name(role)} disagrees with {self.name}.{method}{detail}"
            f"{' at ' + _words(first, axes) if first else ''}: kernel {got[first].item()!r} vs "
            f"numpy "
            f"{expected[first].item()!r}; {int(bad.sum())} of {bad.size} values differ, largest "
            f"difference {largest:.3g} (relative {relative:.3g}); {rule}")

    def tunables(self, rng, per_candidate: bool) -> dict[str, np.ndarray]:
        """(B,) values of the tunables (and gains): drawn, or the instance's (not per candidate)."""
        values = {}
        for p in self.cls.tunable_params():
            base = getattr(self.component, p.name)
            values[p.name] = (sample_values(rng, p, base) if per_candidate
                              else np.full(BATCH, float(base)))
        for p in self.cls.gain_params():
            values[p.name] = sample_values(rng, p)
        return values

    def tune(self, values: Mapping[str, np.ndarray], b: int) -> np.ndarray:
        return np.array([values[p.name][b] for p in self.cls.tunable_params()], dtype=np.float64)

    def rng(self, seed, *salt):
        return np.random.default_rng([seed, *salt])

    # -- terms ----------------------------------------------------------------------------
    def check_terms(self):
        if issubclass(self.cls, StatefulTerm):
            self.check_stateful_terms()
            return
        for seed in self.seeds:
            for dim, obstacles in self.contexts(seed):
                layout = Layout(AGENTS, dim, obstacles, DT)
                packed = self.pack(layout)
                if packed is None:
                    continue
                work = _Workspaces(layout)
                for number, variant in enumerate(("random", "crowded")):
                    rng = self.rng(seed, dim, obstacles, number, 1)
                    build = make_context if variant == "random" else make_crowded_context
                    ctx = build(rng, dim=dim, obstacles=obstacles, stage="control")
                    params = self.tunables(rng, per_candidate=True)
                    expected = self.component.acceleration(ctx, params)
                    owns = [_Own(packed) for _ in range(BATCH)]
                    got = self.term_step(packed, work, ctx, params, owns)
                    self.compare("accelerate", got, expected, "acceleration()",
                                 ("candidate", "agent", "axis"), f" ({variant} context)")

    def term_step(self, packed, work, ctx, params, owns):
        """The loop's control step of a term for every candidate: ``prepare``, then
        ``accelerate`` for each agent; (B, A, D)."""
        spec, gain = self.spec, self.cls.gain_params()[0].name
        dim = ctx.positions.shape[-1]
        got = np.full((BATCH, AGENTS, dim), np.nan)
        for b in range(BATCH):
            tune, own = self.tune(params, b), owns[b]
            if "prepare" in self.functions:
                self.call("prepare", packed.data, tune,
                          *_reads(spec.prepare_reads, ctx, b, own, work, DT), writes=own.arrays)
            reads = _reads(spec.reads, ctx, b, own, work, DT)
            for i in range(AGENTS):
                out = self.vector("accelerate", self.call(
                    "accelerate", i, float(params[gain][b]), packed.data, tune, *reads,
                    writes=own.arrays), 3, "ax, ay, az")
                got[b, i] = out[:dim]
        return got

    def check_stateful_terms(self):
        """Both sides over sequences of control steps, the state kept (zero at the start)."""
        for packed, work, variant, steps, rng in self.sequence_runs("control", 11):
            params = self.tunables(rng, per_candidate=True)
            state = self.component.init_state(BATCH)
            owns = [_Own(packed) for _ in range(BATCH)]
            for k, ctx in enumerate(steps):
                expected = self.component.acceleration(ctx, params, state, DT)
                got = self.term_step(packed, work, ctx, params, owns)
                self.compare("prepare+accelerate", got, expected, "acceleration()",
                             ("candidate", "agent", "axis"),
                             f" ({variant}, step {k} of {len(steps)}, state kept)")

    # -- dynamics ---------------------------------------------------------------------------
    def check_dynamics(self):
        for seed in self.seeds:
            for dim in self.dims:
                self.where = f"{self.label}, seed={seed}, D={dim}"
                layout = Layout(AGENTS, dim, 0, DT)
                packed = self.pack(layout)
                if packed is None:
                    continue
                rng = self.rng(seed, dim, 2)
                ctx = make_context(rng, dim=dim, obstacles=0, stage="observe")
                r, v = np.array(ctx.positions), np.array(ctx.velocities)
                tunes = self.tunables(rng, per_candidate=True)
                owns = [_Own(packed) for _ in range(BATCH)]
                for b in range(BATCH):
                    if "start" in self.functions:
                        self.call("start", packed.data, self.tune(tunes, b), owns[b].state,
                                  writes=owns[b].arrays)
                for k in range(DYNAMICS_STEPS):
                    a = rng.normal(0.0, 1.5, r.shape)
                    r_np, v_np = self.component.step(r, v, a, DT, tunes)
                    r_k, v_k = np.full_like(r, np.nan), np.full_like(v, np.nan)
                    for b in range(BATCH):
                        rn, vn = np.full(r.shape[1:], np.nan), np.full(r.shape[1:], np.nan)
                        self.call("step", packed.data, self.tune(tunes, b), owns[b].state,
                                  float(DT), _row(r, b), _row(v, b), _row(a, b), rn, vn,
                                  writes=(*owns[b].arrays, rn, vn))
                        r_k[b], v_k[b] = rn, vn
                    detail = f" (step {k}, positions)"
                    self.compare("step", r_k, r_np, "step()", ("candidate", "agent", "axis"),
                                 detail)
                    self.compare("step", v_k, v_np, "step()", ("candidate", "agent", "axis"),
                                 detail.replace("positions", "velocities"))
                    r, v = np.array(r_np), np.array(v_np)

    # -- limits --------------------------------------------------------------------------
    def check_limits(self):
        for seed in self.seeds:
            for dim in self.dims:
                self.where = f"{self.label}, seed={seed}, D={dim}"
                layout = Layout(AGENTS, dim, 0, DT)
                packed = self.pack(layout)
                if packed is None:
                    continue
                rng = self.rng(seed, dim, 3)
                ctx = make_context(rng, dim=dim, obstacles=0, stage="observe")
                tunes = self.tunables(rng, per_candidate=False)
                u = ctx.acceleration * rng.uniform(0.1, 4.0, (BATCH, AGENTS, 1))
                u[0, 0] = 0.0
                v = np.array(ctx.velocities) * rng.uniform(0.1, 3.0, (BATCH, AGENTS, 1))
                u_np, sat_np = self.component.limit(u, v)
                u_k = np.full_like(u, np.nan)
                sat_k = np.zeros((BATCH, AGENTS), dtype=bool)
                for b in range(BATCH):
                    for i in range(AGENTS):
                        az = float(u[b, i, 2]) if dim == 3 else 0.0
                        out = self.vector("limit", self.call(
                            "limit", packed.data, self.tune(tunes, b), float(u[b, i, 0]),
                            float(u[b, i, 1]), az), 4, "ax, ay, az, saturated")
                        u_k[b, i], sat_k[b, i] = out[:dim], bool(out[3])
                self.compare("limit", u_k, u_np, "limit()", ("candidate", "agent", "axis"),
                             " (command)")
                self.compare("limit", sat_k, sat_np, "limit()", ("candidate", "agent"),
                             " (saturated)")
                v_np = self.component.limit_speed(v)
                v_k = np.full_like(v, np.nan)
                for b in range(BATCH):
                    row = _row(v, b)
                    self.call("limit_speed", packed.data, self.tune(tunes, b), row, writes=(row,))
                    v_k[b] = row
                self.compare("limit_speed", v_k, v_np, "limit_speed()",
                             ("candidate", "agent", "axis"))

    # -- obstacles -------------------------------------------------------------------------
    def check_obstacles(self):
        for seed in self.seeds:
            for dim in self.dims:
                self.where = f"{self.label}, seed={seed}, D={dim}"
                layout = Layout(AGENTS, dim, 1, DT)
                packed = self.pack(layout)
                if packed is None:
                    continue
                rng = self.rng(seed, dim, 4)
                tunes = self.tunables(rng, per_candidate=True)
                radius = [self.call("radius", packed.data, self.tune(tunes, b)) for b in range(BATCH)]
                self.compare("radius", np.array(radius, dtype=np.float64),
                             np.asarray(self.component.radius_of(tunes, BATCH), dtype=np.float64),
                             "radius_of()", ("candidate",))
                scale = np.where(rng.random((BATCH, POINTS, 1)) < 0.5, 10.0, 60.0)
                points = rng.uniform(-1.0, 1.0, (BATCH, POINTS, dim)) * scale
                t = float(rng.uniform(0.0, 100.0))
                distance, direction = self.component.measure(points, t, tunes)
                d_k = np.full((BATCH, POINTS), np.nan)
                dir_k = np.full((BATCH, POINTS, dim), np.nan)
                for b in range(BATCH):
                    for n in range(POINTS):
                        z = float(points[b, n, 2]) if dim == 3 else 0.0
                        out = self.vector("measure", self.call(
                            "measure", packed.data, self.tune(tunes, b), t, float(points[b, n, 0]),
                            float(points[b, n, 1]), z), 4, "distance, dx, dy, dz")
                        d_k[b, n], dir_k[b, n] = out[0], out[1:1 + dim]
                detail = f" at t = {t:g} s"
                self.compare("measure", d_k, distance, "measure()", ("candidate", "point"),
                             detail + " (distance)")
                self.compare("measure", dir_k, direction, "measure()",
                             ("candidate", "point", "axis"), detail + " (direction)")
                self.check_passed(packed, tunes, points[:, 0, :], rng, t)

    def check_passed(self, packed, tunes, position, rng, t):
        """The loop's passage (the ``passed`` kernel, else ``measure``'s direction . velocity >
        0) against ``passed``."""
        velocity = rng.normal(0.0, 5.0, position.shape)
        expected = np.asarray(self.component.passed(position, velocity, t, tunes))
        dim = position.shape[1]
        got = np.zeros(BATCH, dtype=bool)
        own = "passed" in self.functions
        for b in range(BATCH):
            z = float(position[b, 2]) if dim == 3 else 0.0
            vz = float(velocity[b, 2]) if dim == 3 else 0.0
            point = (t, float(position[b, 0]), float(position[b, 1]), z)
            if own:
                got[b] = bool(self.call("passed", packed.data, self.tune(tunes, b), *point,
                                        float(velocity[b, 0]), float(velocity[b, 1]), vz))
                continue
            out = self.call("measure", packed.data, self.tune(tunes, b), *point)
            dot = 0.0
            for d in range(dim):
                dot += out[1 + d] * float(velocity[b, d])
            got[b] = dot > 0.0
        rule = "its passed kernel" if own else "measure's direction . velocity > 0"
        self.compare("passed" if own else "measure", got, expected, "passed()", ("candidate",),
                     f" (the loop's passage: {rule})")

    # -- leaders ----------------------------------------------------------------------------
    def check_leaders(self):
        position, _ = self.component.state(0.0, 1)
        dim = int(np.asarray(position).shape[-1])
        for seed in self.seeds:
            self.where = f"{self.label}, seed={seed}, D={dim}"
            packed = self.pack(Layout(AGENTS, dim, 0, DT))
            if packed is None:
                continue
            rng = self.rng(seed, 5)
            grid = np.arange(0, 2000, int(rng.integers(3, 9)))
            times = np.concatenate([[0.0], grid * DT, rng.uniform(0.0, 3000.0, 60)])
            r_np = np.full((len(times), dim), np.nan)
            v_np = np.full((len(times), dim), np.nan)
            r_k, v_k = np.full_like(r_np, np.nan), np.full_like(v_np, np.nan)
            for n, t in enumerate(times):
                r, v = self.component.state(float(t), 1)
                r_np[n], v_np[n] = np.asarray(r)[0], np.asarray(v)[0]
                rk, vk = np.full(dim, np.nan), np.full(dim, np.nan)
                self.call("state", packed.data, float(t), rk, vk, writes=(rk, vk))
                r_k[n], v_k[n] = rk, vk
            detail = f" at t = {', '.join(f'{t:g}' for t in times[:3])}, ... s"
            self.compare("state", r_k, r_np, "state()", ("time number", "axis"),
                         detail + " (position)")
            self.compare("state", v_k, v_np, "state()", ("time number", "axis"),
                         detail + " (velocity)")

    # -- checks ------------------------------------------------------------------------------
    def check_checks(self):
        spec = self.spec
        for seed in self.seeds:
            for dim, obstacles in self.contexts(seed):
                layout = Layout(AGENTS, dim, obstacles, DT)
                packed = self.pack(layout)
                if packed is None:
                    continue
                work = _Workspaces(layout)
                for number, variant in enumerate(("random", "crowded", "non-finite")):
                    rng = self.rng(seed, dim, obstacles, number, 6)
                    if variant == "random":
                        ctx = make_context(rng, dim=dim, obstacles=obstacles)
                    else:
                        ctx = make_crowded_context(rng, dim=dim, obstacles=obstacles,
                                                   nonfinite=variant == "non-finite")
                    if set(spec.reads) & set(_FILTER):
                        add_filter_record(ctx, rng)
                    tunes = self.tunables(rng, per_candidate=False)
                    with np.errstate(all="ignore"):
                        expected = self.component.failed(ctx)
                    got = np.zeros(BATCH, dtype=bool)
                    for b in range(BATCH):
                        own = _Own(packed)
                        got[b] = bool(self.call("failed", packed.data, self.tune(tunes, b),
                                                *_reads(spec.reads, ctx, b, own, work, DT),
                                                writes=own.arrays))
                    self.compare("failed", got, expected, "failed()", ("candidate",),
                                 f" ({variant} context)")

    # -- schedules ----------------------------------------------------------------------------
    def check_schedules(self):
        spec = self.spec
        for packed, work, variant, steps, rng in self.sequence_runs("schedule", 7):
            params = self.tunables(rng, per_candidate=True)
            state = self.component.init_state(BATCH)
            owns = [_Own(packed) for _ in range(BATCH)]
            for k, ctx in enumerate(steps):
                expected = np.asarray(self.component.select(ctx, params, state))
                got = np.zeros(BATCH, dtype=np.int64)
                for b in range(BATCH):
                    mode = self.call("select", packed.data, self.tune(params, b),
                                     *_reads(spec.reads, ctx, b, owns[b], work, DT),
                                     writes=owns[b].arrays)
                    got[b] = int(mode)
                self.compare("select", got, expected, "select()", ("candidate",),
                             f" ({variant}, step {k} of {len(steps)}, state kept)")

    def sequences(self, seed, dim, obstacles, stage):
        """(variant, contexts): a synthetic run, and independent random steps."""
        return _sequences(seed, dim, obstacles, stage)

    def sequence_runs(self, stage, salt):
        """``(packed, work, variant, steps, rng)`` for every seed, context shape and sequence of
        ``stage`` (shapes the component does not pack are skipped); ``salt`` keeps each
        check's random numbers its own."""
        for seed in self.seeds:
            for dim, obstacles in self.contexts(seed):
                layout = Layout(AGENTS, dim, obstacles, DT)
                packed = self.pack(layout)
                if packed is None:
                    continue
                work = _Workspaces(layout)
                for number, (variant, steps) in enumerate(self.sequences(seed, dim, obstacles,
                                                                         stage)):
                    yield packed, work, variant, steps, self.rng(seed, dim, obstacles, number, salt)

    # -- metrics ---------------------------------------------------------------------------
    def check_metrics(self):
        spec = self.spec
        for packed, work, variant, steps, rng in self.sequence_runs("observe", 10):
            if set(spec.reads) & set(_FILTER):
                for ctx in steps:
                    add_filter_record(ctx, rng)
            self.metric_run(packed, work, variant, steps, rng)

    def metric_run(self, packed, work, variant, steps, rng):
        """Both sides over ``steps``; after each update, the readings compared (earliest first)."""
        spec, component = self.spec, self.component
        params = self.tunables(rng, per_candidate=True)
        state = component.init_state(BATCH)
        owns = [_Own(packed) for _ in range(BATCH)]
        tunes = [self.tune(params, b) for b in range(BATCH)]
        if "start" in self.functions:
            for b in range(BATCH):
                self.call("start", packed.data, tunes[b], owns[b].state, writes=owns[b].arrays)
        readings = ("value", "done", "partial") if self.settling else ("value",)
        got = {role: np.zeros((len(steps), BATCH)) for role in readings}
        expected = {role: np.zeros((len(steps), BATCH)) for role in readings}
        for k, ctx in enumerate(steps):
            component.update(ctx, params, state, DT)
            for b in range(BATCH):
                self.call("update", packed.data, tunes[b],
                          *_reads(spec.reads, ctx, b, owns[b], work, DT), writes=owns[b].arrays)
            for role in readings:
                expected[role][k] = getattr(component, role)(state)
                got[role][k] = [self.call(role, packed.data, tunes[b], owns[b].state)
                                for b in range(BATCH)]
        if self.settling:
            # the loop reads a settling metric's value only once it is done
            done = expected["done"] != 0.0
            got["value"] = np.where(done, got["value"], np.nan)
            expected["value"] = np.where(done, expected["value"], np.nan)
            got["done"], expected["done"] = got["done"] != 0.0, done
        where_done = {"value": ", where done"} if self.settling else {}
        detail = {role: f" (update then {role}{where_done.get(role, '')}, {variant} of "
                        f"{len(steps)} steps)" for role in readings}

        def first(role):
            found = _disagreement(got[role], expected[role], self.rtol, self.atol)
            return len(steps) if found is None else int(np.argwhere(found[0])[0][0])

        chain = "+".join(r for r in ("start", "update") if r in self.functions)
        for role in sorted(readings, key=first):   # the earliest disagreement is reported
            self.compare(f"{chain}+{role}", got[role], expected[role], f"{role}()",
                         ("step", "candidate"), detail[role])


#: the arguments every kernel of a role takes before what its description lists
_SIGNATURES = {"accelerate": ("i", "gain", "data", "tune"), "prepare": ("data", "tune"),
               "select": ("data", "tune"), "failed": ("data", "tune"), "update": ("data", "tune"),
               "step": ("data", "tune", "state", "dt", "r", "v", "a", "r_next", "v_next"),
               "start": ("data", "tune", "state"), "value": ("data", "tune", "state"),
               "done": ("data", "tune", "state"), "partial": ("data", "tune", "state"),
               "limit": ("data", "tune", "ax", "ay", "az"),
               "limit_speed": ("data", "tune", "v_next"),
               "measure": ("data", "tune", "t", "x", "y", "z"), "radius": ("data", "tune"),
               "passed": ("data", "tune", "t", "x", "y", "z", "vx", "vy", "vz"),
               "state": ("data", "t", "position", "velocity")}

_SEQUENCES: dict = {}


def _sequences(seed, dim, obstacles, stage):
    """The step sequences of a seed and size, built once per process (their arrays read-only)."""
    key = (seed, dim, obstacles, stage)
    if key not in _SEQUENCES:
        run = make_run(np.random.default_rng([seed, dim, obstacles, 8]), dim=dim,
                       obstacles=obstacles, stage=stage, steps=RUN_STEPS)
        rng = np.random.default_rng([seed, dim, obstacles, 9])
        random = [make_context(rng, dim=dim, obstacles=obstacles, stage=stage, step=k)
                  for k in range(RANDOM_STEPS)]
        out = [("synthetic run", run), ("random steps", random)]
        if stage == "observe":
            crowded = [make_crowded_context(rng, dim=dim, obstacles=obstacles, step=k)
                       for k in range(RANDOM_STEPS)]
            out.append(("crowded random steps", crowded))
        for _, steps in out:
            for ctx in steps:
                for value in list(ctx.__dict__.values()):
                    if isinstance(value, np.ndarray):
                        value.setflags(write=False)
        _SEQUENCES[key] = out
    return _SEQUENCES[key]


def _overridden(cls: type, spec) -> str | None:
    """A mirrored numpy method overridden below the class that declares ``kernels``."""
    owner = next((k for k in cls.__mro__ if "kernels" in k.__dict__), None)
    for method in spec.mirrors:
        defined = next((k for k in cls.__mro__ if method in k.__dict__), None)
        if defined is not None and owner is not None and defined is not owner \
                and issubclass(defined, owner):
            return method
    return None
