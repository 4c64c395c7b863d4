"""Helpers that validate a located YAML tree and say where it is wrong.

Every check raises :class:`~formation.errors.ScenarioError` carrying the
file, the line and the dotted path. Values set with ``--set`` carry their
option instead of a line.
"""

from __future__ import annotations

from typing import Any

from formation.errors import PluginError, ScenarioError
from formation.params import Param
from formation.registry import registry, suggest
from formation.yamlio import LocatedDict, LocatedList


class Where:
    """Reports errors against one source file."""

    def __init__(self, source: str):
        self.source = source
        self.agents: tuple[int, int] | None = None
        """(count, dim) once known: components check their per-agent parameters against it."""

    def error(self, node: Any, key: Any, path: str, message: str) -> ScenarioError:
        line = node.where(key) if isinstance(node, (LocatedDict, LocatedList)) else None
        if isinstance(line, str):  # set on the command line
            return ScenarioError(message, path=path, source=line)
        return ScenarioError(message, path=path, source=self.source, line=line)

    def mapping(self, parent: Any, key: Any, path: str, required: bool = True) -> LocatedDict | None:
        """``parent[key]`` as a mapping (``None`` when absent and not required)."""
        if key not in parent:
            if required:
                raise self.error(parent, key, path, "required section is missing")
            return None
        node = parent[key]
        if not isinstance(node, dict):
            raise self.error(parent, key, path, f"expected a mapping, got {_kind(node)}")
        return _located(node, parent, key)

    def sequence(self, parent: Any, key: Any, path: str, required: bool = True) -> LocatedList | None:
        if key not in parent:
            if required:
                raise self.error(parent, key, path, "required list is missing")
            return None
        node = parent[key]
        if not isinstance(node, list):
            raise self.error(parent, key, path, f"expected a list, got {_kind(node)}")
        return node if isinstance(node, LocatedList) else LocatedList(node)

    def records(self, parent: Any, key: Any, path: str, allowed):
        """Each mapping of the optional list ``parent[key]``, keys checked: ``(i, item, item_path)``."""
        items = self.sequence(parent, key, path, required=False) or []
        allowed = list(allowed)
        for i, item in enumerate(items):
            item_path = f"{path}[{i}]"
            if not isinstance(item, dict):
                raise self.error(items, i, item_path, f"expected a mapping with {', '.join(allowed)}")
            self.keys(item, item_path, allowed)
            yield i, item, item_path

    def keys(self, node: LocatedDict, path: str, allowed) -> None:
        """Unknown keys are errors, with the closest allowed names suggested."""
        allowed = list(allowed)
        for key in node:
            if key not in allowed:
                sub = f"{path}.{key}" if path else str(key)
                raise self.error(node, key, sub, f"unknown key{suggest(key, allowed)}; "
                                 f"expected one of: {', '.join(map(str, allowed))}")

    def field(self, node: LocatedDict, param: Param, path: str) -> Any:
        """The checked value of ``node[param.name]``, or its default."""
        sub = f"{path}.{param.name}" if path else param.name
        if param.name not in node:
            if param.required:
                raise self.error(node, param.name, sub, f"required field is missing "
                                 f"(expected {param.expected()})")
            return param.default
        try:
            return param.check(node[param.name])
        except ValueError as exc:
            raise self.error(node, param.name, sub, str(exc)) from None

    def component(self, parent: Any, key: Any, path: str, group: str, exclude=("kind",)):
        """Build the plug-in described by ``parent[key]`` (``{kind: ..., params...}`` or ``kind``)."""
        if isinstance(parent, dict) and key not in parent:
            from formation.registry import registry as installed

            raise self.error(parent, key, path, f"required section is missing (a {group} plug-in: "
                             f"{{kind: NAME, ...}}; installed: {', '.join(installed().names(group))})")
        node = parent[key]
        if isinstance(node, str):
            node = _as_located({"kind": node}, parent, key)
        elif not isinstance(node, dict):
            raise self.error(parent, key, path, f"expected a mapping with 'kind', got {_kind(node)}")
        node = _located(node, parent, key)
        if "kind" not in node:
            raise self.error(parent, key, f"{path}.kind", f"required field is missing (a {group} "
                             f"plug-in name; installed: {', '.join(registry().names(group))})")
        kind = node["kind"]
        if not isinstance(kind, str):
            raise self.error(node, "kind", f"{path}.kind", f"expected a plug-in name, got {kind!r}")
        try:
            cls = registry().get(group, kind)
        except PluginError as exc:
            raise self.error(node, "kind", f"{path}.kind", str(exc)) from None
        declared = {p.name: p for p in cls.params if p.role != "gain"}
        values = {}
        for name in node:
            if name in exclude:
                continue
            if name not in declared:
                gains = [p.name for p in cls.params if p.role == "gain"]
                hint = " (gains are set in controller.gains)" if name in gains else ""
                raise self.error(node, name, f"{path}.{name}", f"unknown parameter of {kind}"
                                 f"{hint}{suggest(name, declared)}; expected one of: "
                                 f"{', '.join(declared) or 'none'}")
            values[name] = self.field(node, declared[name], path)
        try:
            instance = cls(**values)
            if self.agents is not None:
                instance.check_dimensions(*self.agents)
            return instance, node
        except (PluginError, ValueError) as exc:
            message = str(exc)
            field, _, rest = message.partition(": ")
            if field in declared and rest:
                raise self.error(node, field, f"{path}.{field}", rest) from None
            raise self.error(parent, key, path, f"{kind}: {message}") from None


def _kind(value: Any) -> str:
    if value is None:
        return "null"
    if isinstance(value, bool):
        return f"boolean {value}"
    if isinstance(value, (int, float)):
        return f"number {value!r}"
    if isinstance(value, str):
        return f"string {value!r}"
    if isinstance(value, list):
        return "a list"
    return type(value).__name__


def _as_located(mapping: dict, parent: Any, key: Any) -> LocatedDict:
    node = LocatedDict(mapping)
    line = parent.where(key) if isinstance(parent, (LocatedDict, LocatedList)) else None
    node.line = line
    node.lines = {k: line for k in mapping}
    return node


def _located(node: dict, parent: Any, key: Any) -> LocatedDict:
    return node if isinstance(node, LocatedDict) else _as_located(node, parent, key)
