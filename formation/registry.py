"""Plug-in discovery through entry points, with errors that teach.

Every component is found by name in an entry-point group; the toolkit's own
built-ins are registered in its ``pyproject.toml`` exactly as a third party's
would be. A plug-in that fails to import is reported with its distribution
and does not take the others down; two distributions claiming one name is an
error naming both. Unknown names get "did you mean" suggestions and the list
of installed names.
"""

from __future__ import annotations

from dataclasses import dataclass
from importlib import metadata
from typing import Any

from formation.errors import UNREGISTERED, PluginError, set_distribution_namer
from formation.suggest import suggest  # noqa: F401  (formation.registry.suggest, as before)

GROUPS = {
    "dynamics": "formation.dynamics",
    "terms": "formation.terms",
    "schedules": "formation.schedules",
    "leaders": "formation.leaders",
    "obstacles": "formation.obstacles",
    "limits": "formation.limits",
    "checks": "formation.checks",
    "metrics": "formation.metrics",
    "filters": "formation.filters",
    "optimisers": "formation.optimisers",
}


@dataclass
class Entry:
    """One registered plug-in.

    Attributes
    ----------
    group : str
        Short group name (``"terms"``).
    name : str
        The plug-in's name, its ``kind:`` in YAML.
    value : str
        ``module:attribute`` of the entry point.
    distribution : str
        Name of the installed distribution that registered it.
    """

    group: str
    name: str
    value: str
    distribution: str
    _entry_point: Any = None
    _loaded: Any = None
    error: str | None = None

    def load(self):
        if self._loaded is None and self.error is None:
            try:
                obj = self._entry_point.load()
            except (Exception, SystemExit) as exc:  # any import failure of a third party's code
                self.error = f"{type(exc).__name__}: {exc}"
            else:
                self.error = _not_a_plugin(self.group, obj)
            if self.error is None:
                if isinstance(obj, type) and not getattr(obj, "name", ""):
                    obj.name = self.name
                elif isinstance(obj, type) and obj.name != self.name:
                    # one class registered under two names: give each name its own subclass
                    obj = type(obj.__name__, (obj,), {"name": self.name, "__doc__": obj.__doc__,
                                                      "__module__": obj.__module__})
                self._loaded = obj
        if self.error is not None:
            raise PluginError(f"plug-in {self.name!r} ({self.group}) from distribution "
                              f"{self.distribution!r} failed to load: {self.error}")
        return self._loaded


def _interface(group: str):
    """The base class of every plug-in of ``group``; ``None`` for a group the toolkit does not know.

    The bases are the public contracts, the layer below the registry (docs/architecture.md,
    "Layers"): :mod:`formation.interfaces` and the optimiser contract :mod:`formation.optimiser`,
    which depends on a problem protocol only (never on the concrete problem, the API layer).
    """
    from formation import interfaces, optimiser

    return {"dynamics": interfaces.Dynamics, "terms": interfaces.ControllerTerm,
            "schedules": interfaces.GainSchedule, "leaders": interfaces.Leader,
            "obstacles": interfaces.Obstacle, "limits": interfaces.Limits,
            "checks": interfaces.FailureCheck, "metrics": interfaces.Metric,
            "filters": interfaces.SafetyFilter,
            "optimisers": optimiser.Optimiser}.get(group)


def _not_a_plugin(group: str, obj) -> str | None:
    """Why ``obj``, loaded from an entry point of ``group``, is not a plug-in; ``None`` if it is."""
    base = _interface(group)
    if base is None:
        return None
    if isinstance(obj, type) and issubclass(obj, base):
        return _outdated(obj, base)
    what = f"class {obj.__module__}.{obj.__qualname__}" if isinstance(obj, type) else repr(obj)
    # the contracts are defined in submodules of formation.interfaces and imported from it
    where = "formation.interfaces" if base.__module__.startswith("formation.interfaces.") \
        else base.__module__
    return (f"TypeError: the entry point gives {what}, which is not a subclass of "
            f"{where}.{base.__qualname__}")


def _outdated(cls: type, base: type) -> str | None:
    """Why ``cls`` was written for another plug-in API (``None``: it fits this one).

    Its declared ``api_version`` may not be newer than this formation's; every contract method
    it overrides must accept the positional arguments the engine passes (the contract's
    required parameters), else the message names the contract's signature and the changes
    since the version it declares.
    """
    import inspect

    from formation.interfaces.versions import API_VERSION, changes_since

    declared = getattr(cls, "api_version", None)
    if declared is not None and (not isinstance(declared, int) or declared > API_VERSION):
        return (f"TypeError: {cls.__qualname__} declares plug-in api_version {declared!r}; this "
                f"formation implements API {API_VERSION}: upgrade formation")
    for name, contract in _contract_methods(cls, base):
        impl = inspect.getattr_static(cls, name)
        if not inspect.isfunction(impl) or impl is contract:
            continue
        wanted = inspect.signature(contract)
        required = [p for p in wanted.parameters.values()
                    if p.kind in (p.POSITIONAL_ONLY, p.POSITIONAL_OR_KEYWORD) and p.default is p.empty]
        try:
            inspect.signature(impl).bind(*range(len(required)))
        except TypeError:
            owner = next(k for k in cls.__mro__ if name in k.__dict__ and k.__dict__[name] is contract)
            changed = changes_since(declared if declared is not None else 1, f"{owner.__name__}.{name}")
            return (f"TypeError: {cls.__qualname__}.{name}{_plain(inspect.signature(impl))} cannot "
                    f"take the contract's {owner.__name__}.{name}{_plain(wanted)} (plug-in API "
                    f"{API_VERSION}"
                    + (f"; {'; '.join(changed)}" if changed else "") + "): see the CHANGELOG")
    return None


def _plain(signature) -> str:
    """``(self, positions, t, params)``: a signature without annotations or defaults."""
    return "(" + ", ".join(p.name for p in signature.parameters.values()) + ")"


def _contract_methods(cls: type, base: type):
    """``(name, contract function)`` of every public method the contracts define for ``cls``:
    for each name, the definition in the most specific contract class of its MRO."""
    seen = set()
    for klass in cls.__mro__:
        if not klass.__module__.startswith(("formation.interfaces", "formation.optimiser")):
            continue
        for name, value in vars(klass).items():
            if name.startswith("_") or name in seen or not callable(value) or isinstance(value, type):
                continue
            if isinstance(value, (staticmethod, classmethod, property)):
                continue
            seen.add(name)
            yield name, value


class Registry:
    """All plug-ins of every group, discovered once from installed metadata."""

    def __init__(self, entries: list[Entry] | None = None):
        self._groups: dict[str, dict[str, Entry]] = {g: {} for g in GROUPS}
        self.conflicts: list[str] = []
        for entry in entries if entries is not None else _discover():
            self.add(entry)

    def add(self, entry: Entry) -> None:
        group = self._groups.setdefault(entry.group, {})
        other = group.get(entry.name)
        if other is not None and other.value != entry.value:
            self.conflicts.append(
                f"plug-in name {entry.name!r} in group {GROUPS.get(entry.group, entry.group)} is claimed "
                f"by distribution {other.distribution!r} ({other.value}) and by "
                f"{entry.distribution!r} ({entry.value})")
            return
        group[entry.name] = entry

    def names(self, group: str) -> list[str]:
        return sorted(self._groups.get(group, {}))

    def entries(self, group: str) -> list[Entry]:
        return [self._groups[group][n] for n in self.names(group)]

    def get(self, group: str, name: str):
        """The class registered as ``name`` in ``group``.

        Raises
        ------
        PluginError
            Unknown name (with suggestions and the installed names), a name
            claimed twice, or a plug-in that fails to import.
        """
        for conflict in self.conflicts:
            if f"name {name!r} in group {GROUPS.get(group, group)} " in conflict:
                raise PluginError(conflict)
        known = self._groups.get(group, {})
        if name not in known:
            installed = ", ".join(self.names(group)) or "none"
            raise PluginError(f"unknown {group} plug-in {name!r}{suggest(name, known)}; "
                              f"installed: {installed}")
        return known[name].load()


def _discover() -> list[Entry]:
    entries = []
    selected = metadata.entry_points()
    for short, full in GROUPS.items():
        for ep in selected.select(group=full):
            dist = ep.dist.name if getattr(ep, "dist", None) is not None else "unknown"
            entries.append(Entry(short, ep.name, ep.value, dist, ep))
    return entries


_REGISTRY: Registry | None = None


def registry() -> Registry:
    """The process-wide registry (discovered on first use)."""
    global _REGISTRY
    if _REGISTRY is None:
        _REGISTRY = Registry()
    return _REGISTRY


def reset_registry() -> None:
    """Forget discovered plug-ins (after installing one at run time, or in tests)."""
    global _REGISTRY
    _REGISTRY = None


def distribution_of(group: str, name: str) -> str:
    """The distribution that registered ``name`` in ``group``, or ``"an unregistered class"``."""
    for entry in registry().entries(group):
        if entry.name == name:
            return entry.distribution
    return UNREGISTERED


# the engine's PluginFailure names a failing plug-in's distribution through this (the engine,
# a lower layer, does not import the registry)
set_distribution_namer(distribution_of)
