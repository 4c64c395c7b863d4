"""Checks on the class itself, before any instance: interface, declarations, sample parameters."""

from __future__ import annotations

import inspect
from typing import Iterable, Mapping

from formation.interfaces import SettlingMetric
from formation.params import Param
from formation.testing.config import DIMS, INTERFACES, OPTIMISERS
from formation.testing.report import ConformanceReport


def _interfaces() -> dict[str, type]:
    from formation.optimiser import Optimiser

    return {**INTERFACES, OPTIMISERS: Optimiser}


def default_registry():
    """The installed plug-ins' registry (what the kits check when given none)."""
    from formation.registry import registry

    return registry()


def resolve_group(cls: type, group: str | None) -> str:
    """The group ``cls`` is checked as: ``group`` if given (and matching), else its interface's."""
    interfaces = _interfaces()
    found = [g for g, base in interfaces.items() if issubclass(cls, base)]
    if group is None:
        if not found:
            raise AssertionError(f"{cls.__name__} subclasses none of the interfaces "
                                 f"({', '.join(b.__name__ for b in interfaces.values())}); "
                                 "pass group= or derive from one")
        return found[0]
    if group not in interfaces:
        raise AssertionError(f"the conformance kit has no checks for group {group!r}; groups: "
                             f"{', '.join(interfaces)}")
    if not issubclass(cls, interfaces[group]):
        raise AssertionError(f"{cls.__name__} is checked as a {group} plug-in but does not subclass "
                             f"{interfaces[group].__name__}")
    return group


def check_class(cls: type, group: str, report: ConformanceReport) -> None:
    """Concrete, ``params`` well declared, and the group's class attributes right."""
    name = cls.__name__
    if inspect.isabstract(cls):
        missing = ", ".join(sorted(getattr(cls, "__abstractmethods__", ())))
        raise AssertionError(f"{name} is abstract: it does not implement {missing}")
    _check_declarations(cls, group)
    extra = _GROUP_CHECKS.get(group)
    if extra is not None:
        extra(cls)
    report.checks.append("class")


def _check_declarations(cls: type, group: str) -> None:
    name, declared = cls.__name__, cls.params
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
    if group == OPTIMISERS and any(p.role == "tunable" for p in declared):
        raise AssertionError(f"{name} declares tunable parameters, but an optimiser's options are "
                             "static (role='static')")


def _check_schedule_class(cls: type) -> None:
    modes = cls.modes
    if (not isinstance(modes, tuple) or not modes or not all(isinstance(m, str) and m for m in modes)
            or len(set(modes)) != len(modes)):
        raise AssertionError(f"{cls.__name__}.modes must be a non-empty tuple of unique mode names, "
                             f"got {modes!r}")


def _check_check_class(cls: type) -> None:
    if not isinstance(cls.reason, str) or not cls.reason.strip():
        raise AssertionError(f"{cls.__name__}.reason must be a non-empty string (it is the failure "
                             f"reported to users), got {cls.reason!r}")


def _check_metric_class(cls: type) -> None:
    name, result = cls.__name__, cls.result_name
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


def _check_optimiser_class(cls: type) -> None:
    for flag in ("local", "sees_constraints"):
        if not isinstance(getattr(cls, flag), bool):
            raise AssertionError(f"{cls.__name__}.{flag} must be True or False, got "
                                 f"{getattr(cls, flag)!r}")


_GROUP_CHECKS = {"schedules": _check_schedule_class, "checks": _check_check_class,
                 "metrics": _check_metric_class, OPTIMISERS: _check_optimiser_class}


def configurations(cls: type, params) -> list[dict]:
    """The constructor arguments to check with: ``params``, else ``cls.conformance_params``, else ``{}``."""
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


def dims_of(cls: type, kwargs: Mapping) -> tuple[int, ...]:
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
    """``(group, name)`` of every registered plug-in (of ``group``; groups in ``exclude`` left out).

    Parameters
    ----------
    group : str, optional
        One group; all groups (less ``exclude``) when omitted.
    registry : formation.registry.Registry, optional
        Defaults to the process-wide registry.
    exclude : iterable of str
        Groups to leave out when ``group`` is omitted; by default the
        optimisers, whose checks run optimisations (``exclude=()`` includes
        them, ``group="optimisers"`` checks only them).
    """
    registry = registry or default_registry()
    if group is not None:
        groups = [group]
    else:
        from formation.registry import GROUPS

        groups = [g for g in GROUPS if g not in set(exclude)]
    return [(g, name) for g in groups for name in registry.names(g)]
