"""Conformance checks of safety filters (the ``filters`` group, ``controller.filter``).

:func:`check_filter` checks one :class:`~formation.interfaces.SafetyFilter`
class, :func:`check_filters` every registered one::

    import formation.testing

    def test_my_filter_conforms():
        formation.testing.check_filter(MyFilter, params={"margin": 1.0})

What is checked, for each configuration (``params=``, else the class's
``conformance_params``, else the defaults), in 2-D and 3-D (unless
``dims=`` or ``conformance_dims`` says otherwise) with 0-2 of the kit's
circles, on ordinary and crowded contexts (agents nearer than 2 m, circles
through or beside agents) at the control stage:

- the class subclasses ``SafetyFilter`` and is concrete; ``report_metrics``
  is a tuple of strings; the parameters round-trip through ``get_params``;
- ``attach(limits, dynamics, dt)`` accepts the kit's test doubles (a norm
  clip of 2 m/s^2 and a drag-free double integrator);
- ``filter(ctx, acceleration, params, state, dt)`` returns
  ``(filtered, infeasibility, barrier)`` of shapes (B, A, D), (B, A), (B,),
  float64 ndarrays; ``filtered`` is a new array (it shares no memory with
  the nominal command) and finite, ``infeasibility`` finite and ``>= 0``;
  no input is modified, and a second call with every input read-only gives
  the same bits; each candidate alone gives its row of the batch, bit for
  bit (the tunables arrive as (B,) arrays that differ per candidate);
- when the class declares kernels (``FilterKernels``): ``apply`` called as
  the compiled loop calls it, per candidate and agent, gives the numpy
  method's filtered command and infeasibility, and the loop's fold of its
  barriers (``nan``-propagating minimum over the agents) gives ``barrier``,
  bit for bit (or within ``rtol``).

This module names no built-in plug-in: the doubles are its own.
"""

from __future__ import annotations

import inspect
import math
from typing import Mapping, Sequence

import numpy as np

from formation.interfaces import SafetyFilter
from formation.testing.arrays import copy_tree, freeze_tree
from formation.testing.classes import default_registry
from formation.testing.config import DT
from formation.testing.contexts import clone_ctx, make_context, make_crowded_context, slice_ctx, snapshot_ctx
from formation.testing.report import ConformanceReport

__all__ = ["FILTERS", "check_filter", "check_filters"]

#: the registry group
FILTERS = "filters"
#: the acceleration bound of the kit's limits double, m/s^2
BOUND = 2.0


class _NormClip:
    """The kit's limits double: the 2-norm clip at :data:`BOUND`, no speed limit."""

    max_acceleration = BOUND
    max_speed = None

    def limit(self, acceleration, velocities):
        norm = np.sqrt(np.sum(acceleration ** 2, axis=-1, keepdims=True))
        scale = np.where(norm > BOUND, BOUND / np.where(norm > 0.0, norm, 1.0), 1.0)
        return acceleration * scale, norm[..., 0] > BOUND

    def limit_speed(self, velocities):
        return velocities

    def display_name(self):
        return "the kit's norm clip"


class _DoubleIntegrator:
    """The kit's dynamics double: ``r' = r + v dt + a dt^2 / 2``, ``v' = v + a dt``."""

    def step(self, positions, velocities, acceleration, dt, params):
        return (positions + velocities * dt + acceleration * (dt * dt / 2.0),
                velocities + acceleration * dt)

    def tunable_values(self, params, batch):
        return {}                      # nothing tunable

    def display_name(self):
        return "the kit's double integrator"


def _configurations(cls, params):
    if params is None:
        params = getattr(cls, "conformance_params", None)
        if callable(params):
            params = params()
    if params is None:
        return [{}]
    return [dict(params)] if isinstance(params, Mapping) else [dict(p) for p in params]


def _fail(cls, kwargs, where, message):
    return AssertionError(f"{cls.__name__}.{message} [params={kwargs}, {where}]")


def _tunables(instance, rng, batch):
    """(B,) values of every tunable parameter, different per candidate, inside the bounds."""
    out = {}
    for p in instance.tunable_params():
        value = float(getattr(instance, p.name))
        spread = value * rng.uniform(0.9, 1.0, batch)
        upper = getattr(p, "upper", None)
        if upper is not None:
            spread = np.minimum(spread, upper)
        out[p.name] = np.where(spread > 0.0, spread, value)
    return out


def check_filter(cls: type, params: Mapping | Sequence[Mapping] | None = None, *, seed: int = 0,
                 dims: Sequence[int] | None = None, kernels: bool = True,
                 rtol: float | None = None) -> ConformanceReport:
    """Check one safety-filter class (see the module docstring); raises AssertionError.

    Parameters
    ----------
    cls : type
    params : dict or list of dict, optional
    seed : int
    dims : sequence of int, optional
        Default: ``cls.conformance_dims``, else (2, 3).
    kernels : bool
        Also check the class's kernels, when it declares them (needs numba).
    rtol : float, optional
        Relative tolerance of the kernel comparison; ``None``: bit for bit.
    """
    if not isinstance(cls, type) or not issubclass(cls, SafetyFilter):
        raise AssertionError(f"{getattr(cls, '__name__', cls)!r} does not subclass SafetyFilter")
    if inspect.isabstract(cls):
        raise AssertionError(f"{cls.__name__} is abstract (it must implement filter())")
    metrics = getattr(cls, "report_metrics", ())
    if not isinstance(metrics, tuple) or not all(isinstance(m, str) for m in metrics):
        raise AssertionError(f"{cls.__name__}.report_metrics must be a tuple of metric kinds, "
                             f"got {metrics!r}")
    report = ConformanceReport(cls, FILTERS)
    report.checks.append("class")
    dims = tuple(dims or getattr(cls, "conformance_dims", (2, 3)))
    for number, kwargs in enumerate(_configurations(cls, params)):
        report.configurations.append(dict(kwargs))
        instance = cls(**kwargs)
        again = cls(**instance.get_params()).get_params()
        if again != instance.get_params():
            raise _fail(cls, kwargs, "construction", f"get_params() does not round-trip: "
                        f"{instance.get_params()} -> {again}")
        instance.attach(_NormClip(), _DoubleIntegrator(), DT)
        report.checks.append("round trip, attach")
        rng = np.random.default_rng([seed, number])
        for dim in dims:
            for obstacles in (0, 1, 2):
                for make in (make_context, make_crowded_context):
                    ctx = make(rng, dim=dim, obstacles=obstacles, stage="control")
                    where = f"D={dim}, O={obstacles}, {make.__name__}"
                    _check_call(cls, instance, kwargs, ctx, rng, where, report,
                                kernels=kernels, rtol=rtol)
    return report


def _check_call(cls, instance, kwargs, ctx, rng, where, report, *, kernels, rtol):
    batch, agents, dim = ctx.positions.shape
    nominal = rng.normal(0.0, 1.5, (batch, agents, dim))
    nominal[0, 0] *= 4.0                             # one command beyond the bound
    tune = _tunables(instance, rng, batch)
    snapshot = snapshot_ctx(ctx)
    inputs = copy_tree((nominal, tune))
    state = instance.init_state(batch)
    out = instance.filter(ctx, nominal, tune, state, DT)
    if not (isinstance(out, tuple) and len(out) == 3):
        raise _fail(cls, kwargs, where, "filter must return (filtered, infeasibility, barrier)")
    filtered, infeasibility, barrier = out
    for name, value, shape in (("filtered", filtered, (batch, agents, dim)),
                               ("infeasibility", infeasibility, (batch, agents)),
                               ("barrier", barrier, (batch,))):
        if not isinstance(value, np.ndarray) or value.shape != shape or value.dtype != np.float64:
            got = (f"{type(value).__name__} {getattr(value, 'shape', '')} "
                   f"{getattr(value, 'dtype', '')}")
            raise _fail(cls, kwargs, where, f"filter returned {name} as {got}; the contract is "
                        f"a float64 ndarray of shape {shape}")
    if filtered is nominal or np.shares_memory(filtered, nominal):
        raise _fail(cls, kwargs, where, "filter returned (a view of) its input acceleration; "
                    "it must return a new array")
    if not np.all(np.isfinite(filtered)):
        raise _fail(cls, kwargs, where, "filter returned a non-finite command on finite input")
    if not (np.all(np.isfinite(infeasibility)) and np.all(infeasibility >= 0.0)):
        raise _fail(cls, kwargs, where, f"filter returned infeasibility {infeasibility}; "
                    f"expected finite values >= 0")
    if not (np.array_equal(nominal, inputs[0])
            and all(np.array_equal(tune[k], inputs[1][k]) for k in tune)):
        raise _fail(cls, kwargs, where, "filter mutated its input acceleration or params")
    for key, value in snapshot.items():
        now = ctx.__dict__.get(key)
        if isinstance(value, np.ndarray) and not np.array_equal(now, value, equal_nan=True):
            raise _fail(cls, kwargs, where, f"filter mutated ctx.{key}")
    report.checks.append(f"filter shapes, no mutation [{where}]")
    # read-only inputs: the same bits
    warm = clone_ctx(snapshot, warm=True)
    second = instance.filter(warm, freeze_tree(copy_tree(nominal)), freeze_tree(copy_tree(tune)),
                             instance.init_state(batch), DT)
    for name, a, b in zip(("filtered", "infeasibility", "barrier"), out, second):
        if not np.array_equal(a, b, equal_nan=True):
            raise _fail(cls, kwargs, where, f"filter gave another {name} on read-only inputs "
                        f"(not deterministic, or it writes into its inputs)")
    # each candidate alone
    for b in range(batch):
        one = instance.filter(slice_ctx(snapshot, b), nominal[b:b + 1].copy(),
                              {k: v[b:b + 1].copy() for k, v in tune.items()},
                              instance.init_state(1), DT)
        for name, a, alone in zip(("filtered", "infeasibility", "barrier"), out, one):
            if not np.array_equal(a[b:b + 1], alone, equal_nan=True):
                raise _fail(cls, kwargs, where, f"filter: candidate {b} alone gives another "
                            f"{name} than in the batch")
    report.checks.append(f"filter deterministic, batch equals one by one [{where}]")
    if kernels and getattr(type(instance), "kernels", None) is not None:
        _check_kernel(cls, instance, kwargs, ctx, nominal, tune, out, where, report, rtol)


def _check_kernel(cls, instance, kwargs, ctx, nominal, tune, expected, where, report, rtol):
    try:
        import numba  # noqa: F401
    except ImportError:  # pragma: no cover - only without numba
        report.checks.append(f"kernel not checked (no numba) [{where}]")
        return
    import importlib

    from formation.kernels import FilterKernels, Layout, NoKernel, resolve
    from formation.kernels.npmath import nan_min
    from formation.testing.kernel_checker import _disagreement
    from formation.testing.kernel_inputs import _Own, _reads, _Workspaces

    batch, agents, dim = ctx.positions.shape
    layout = Layout(agents=agents, dim=dim, obstacles=ctx.obstacle_distance.shape[1], dt=DT)
    try:
        spec, packed = resolve(instance, FilterKernels, layout)
    except NoKernel as exc:
        report.checks.append(f"no kernel for this configuration ({exc}) [{where}]")
        return
    module, function = spec.apply.split(":")
    apply = getattr(importlib.import_module(module), function)
    names = [p.name for p in instance.tunable_params()]
    filtered, infeasibility, barrier = expected
    work = _Workspaces(layout)
    for b in range(batch):
        own = _Own(packed)
        tunes = np.array([tune[n][b] for n in names], dtype=np.float64)
        lowest_all = math.nan
        for i in range(agents):
            reads = _reads(spec.reads, ctx, b, own, work, DT)
            nz = float(nominal[b, i, 2]) if dim == 3 else 0.0
            fx, fy, fz, infeasible, lowest = apply(i, packed.data, tunes, *reads,
                                                   float(nominal[b, i, 0]),
                                                   float(nominal[b, i, 1]), nz)
            got = np.array([fx, fy, fz][:dim])
            lowest_all = lowest if i == 0 else nan_min(lowest_all, lowest)
            for name, value, want in (("filtered command", got, filtered[b, i]),
                                      ("infeasibility", infeasible, infeasibility[b, i])):
                if _disagreement(value, want, rtol, 0.0) is not None:
                    raise _fail(cls, kwargs, where, f"kernel {spec.apply} gives candidate {b}, "
                                f"agent {i} the {name} {value!r}; filter() gives {want!r}")
        want = barrier[b] if agents else math.inf
        if _disagreement(lowest_all, want, rtol, 0.0) is not None:
            raise _fail(cls, kwargs, where, f"kernel {spec.apply}: the lowest barrier of "
                        f"candidate {b} over its agents is {lowest_all!r}; filter() gives {want!r}")
    report.checks.append(f"kernel equals filter() [{where}]")


def check_filters(name: str | None = None, *, registry=None, seed: int = 0) -> dict:
    """:func:`check_filter` on every registered filter (or the one named ``name``).

    Returns ``{name: ConformanceReport}``; raises AssertionError listing every failure.
    """
    registry = registry or default_registry()
    names = [n for n in registry.names(FILTERS) if name is None or n == name]
    if name is not None and not names:
        raise AssertionError(f"no filter named {name!r} is registered")
    reports, failures = {}, []
    for n in names:
        try:
            reports[n] = check_filter(registry.get(FILTERS, n), seed=seed)
        except AssertionError as exc:
            failures.append(f"{FILTERS}:{n}: {exc}")
    if failures:
        raise AssertionError(f"{len(failures)} of {len(names)} filter(s) fail the conformance "
                             "suite:\n" + "\n".join(failures))
    return reports
