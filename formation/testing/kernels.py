"""Kernel conformance: every kernel of a component against the numpy method it mirrors.

A component that declares ``kernels`` (:mod:`formation.kernels`) promises
that the compiled backend, which runs the kernels, gives what the numpy
backend, which runs the numpy methods, gives. :func:`check_kernels` holds it
to that: it imports each kernel, calls it from Python (numba compiles it on
its own) on random step contexts in 2-D and 3-D, with 0, 1 and 2 obstacles
and several seeds, exactly as the generated step loop
(:mod:`formation.engine.fast.generate`) calls it, and compares the results with the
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
Modules: this one holds the entry points and :class:`KernelReport`;
``kernel_inputs`` what a kernel reads (:func:`closest_pair_distance`,
:func:`min_clearance`, :func:`add_filter_record`, its own memory, the
loop's workspaces, the step sequences); ``kernel_checker`` the core of a
check (set-up, calling, comparing, the messages); ``kernel_motion``
(dynamics, limits, obstacles, leaders) and ``kernel_context_groups``
(terms, checks, schedules, metrics) the groups' checks. Every name is
importable from here.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Mapping, Sequence

from formation.errors import PluginError
from formation.testing.classes import configurations, default_registry, dims_of, resolve_group
from formation.testing.config import KERNEL_GROUPS
from formation.testing.kernel_checker import KernelCheckBase
from formation.testing.kernel_context_groups import ContextKernelChecks
# what a kernel reads, as the loop computes it, importable from here as before the split
from formation.testing.kernel_inputs import (RANDOM_STEPS, add_filter_record, closest_pair_distance,  # noqa: F401
                            min_clearance)
from formation.testing.kernel_motion import DYNAMICS_STEPS, POINTS, MotionKernelChecks  # noqa: F401
from formation.testing.report import ConformanceReport

__all__ = ["check_kernels", "check_plugin_kernels", "check_registered_kernels",
           "registered_kernel_plugins", "KernelReport", "KERNEL_SEEDS", "THIRD_PARTY_RTOL",
           "KERNEL_GROUPS"]

KERNEL_SEEDS = (0, 1, 2)
"""Seeds of the random contexts of every kernel check."""
THIRD_PARTY_RTOL = 1e-12
"""The relative tolerance a third party's kernels are usually held to."""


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


class _KernelChecker(ContextKernelChecks, MotionKernelChecks, KernelCheckBase):
    """Checks the kernels of one component (one configuration) in every context."""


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
    from formation.testing.classes import registered_plugins

    registry = registry or default_registry()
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
    registry = registry or default_registry()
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
