"""The kit's entry points: one class, or every registered plug-in."""

from __future__ import annotations

from typing import Iterable, Mapping, Sequence

import numpy as np

from formation.errors import PluginError
from formation.testing.checker import Checker
from formation.testing.classes import (check_class, configurations, default_registry, dims_of,
                                       registered_plugins, resolve_group)
from formation.testing.config import OPTIMISERS
from formation.testing.motion import MotionChecks
from formation.testing.optimisers import BUDGET, OptimiserChecks
from formation.testing.report import ConformanceReport
from formation.testing.stateful import StatefulChecks
from formation.testing.stateless import StatelessChecks


class ComponentChecker(StatelessChecks, MotionChecks, StatefulChecks, Checker):
    """Checks one component class (any group but optimisers) with one configuration."""


def check_plugin(cls: type, group: str | None = None, params: Mapping | Sequence[Mapping] | None = None,
                 *, seed: int = 0, dims: Sequence[int] | None = None, scenario=None,
                 budget: int = BUDGET, kernels: bool = True) -> ConformanceReport:
    """Run the conformance suite on one plug-in class.

    Parameters
    ----------
    cls : type
        The plug-in class (not an instance).
    group : str, optional
        Registry group (``"terms"``, ``"metrics"``, ``"optimisers"``, ...);
        inferred from the interface the class subclasses when omitted.
    params : dict or list of dict, optional
        Constructor keyword arguments to check with (several configurations
        as a list). Defaults to ``cls.conformance_params``, else ``{}``.
    seed : int
        Seed of the random contexts, and of the optimiser runs (the checks
        are deterministic for a seed).
    dims : sequence of int, optional
        Spatial dimensions to check; defaults to ``cls.conformance_dims``.
        Without either, a configuration whose vector parameters
        (``kind="vector"`` or ``"vectors"``) have 2 or 3 components is checked
        in that dimension, any other in both 2 and 3.
    scenario : str, Path or Scenario, optional
        Optimisers only: run on this scenario instead of the synthetic
        problem (keep its horizon short).
    budget : int
        Optimisers only: evaluations per run.
    kernels : bool
        When the class declares ``kernels``, also run
        :func:`~formation.testing.check_plugin_kernels` on the same configurations (its
        report is ``report.kernels``), so a kernel that computes another thing than the numpy
        method fails here. ``False`` leaves them to a separate ``check_plugin_kernels``.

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
    group = resolve_group(cls, group)
    report = ConformanceReport(cls, group)
    check_class(cls, group, report)
    if dims is None:
        dims = getattr(cls, "conformance_dims", None)
    for number, kwargs in enumerate(configurations(cls, params)):
        report.configurations.append(dict(kwargs))
        rng = np.random.default_rng([seed, number])
        if group == OPTIMISERS:
            checker = OptimiserChecks(cls, group, kwargs, rng, report, scenario=scenario,
                                      budget=budget, seed=seed)
        else:
            checker = ComponentChecker(cls, group, kwargs, rng, report)
        checker.construct()
        checker.round_trip()
        checker.bad_params()
        checker.run(tuple(dims) if dims is not None else dims_of(cls, kwargs))
    if kernels and getattr(cls, "kernels", None) is not None:
        from formation.testing.kernels import check_plugin_kernels

        report.kernels = check_plugin_kernels(cls, group, params, dims=dims)
        report.checks.append(f"kernels: {len(report.kernels.checks)} comparisons with numpy")
    return report


def check_optimiser(cls: type, params: Mapping | Sequence[Mapping] | None = None, *, scenario=None,
                    budget: int = BUDGET, seed: int = 0) -> ConformanceReport:
    """:func:`check_plugin` for an optimiser: options, then runs on a small problem.

    See :mod:`formation.testing.optimisers` for what a run must satisfy.
    """
    return check_plugin(cls, OPTIMISERS, params, seed=seed, scenario=scenario, budget=budget)


def check_registered(group: str | None = None, name: str | None = None, *, registry=None,
                     seed: int = 0, exclude: Iterable[str] = ("optimisers",),
                     kernels: bool = True) -> dict:
    """Run :func:`check_plugin` on every registered plug-in (of ``group``, or named ``name``);
    ``kernels`` as for :func:`check_plugin`.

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
    registry = registry or default_registry()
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
            reports[(g, n)] = check_plugin(registry.get(g, n), g, seed=seed, kernels=kernels)
        except (AssertionError, PluginError) as exc:
            failures.append(f"{g}:{n} (distribution {entry.distribution!r}, {entry.value}): {exc}")
    if failures:
        raise AssertionError(f"{len(failures)} of {len(targets)} plug-in(s) fail the conformance "
                             "suite:\n" + "\n".join(failures))
    return reports
