"""``--set dotted.path=value`` overrides, applied to a parsed scenario tree before validation.

Paths use dots and list indices (``time.dt``, ``design[0].initial`` or
``design.0.initial``); missing mappings on the way are created. Values given
as text are parsed as YAML with the strict loader. Every overridden value is
marked so a validation error names ``--set`` instead of a file line.
"""

from __future__ import annotations

from typing import Any

from formation.errors import ScenarioError
from formation.yamlio import LocatedDict, LocatedList, load_value


def apply_overrides(tree: LocatedDict, overrides) -> None:
    """Write ``overrides`` (a dict, or ``PATH=VALUE`` strings) into ``tree`` in place."""
    for path, value in _parse_overrides(overrides):
        _apply_override(tree, path, value)


def _parse_overrides(overrides) -> list[tuple[str, Any]]:
    if not overrides:
        return []
    if isinstance(overrides, dict):
        return [(str(k), v) for k, v in overrides.items()]
    out = []
    for item in overrides:
        path, eq, value = str(item).partition("=")
        if not eq or not path.strip():
            raise ScenarioError(f"expected PATH=VALUE, got {item!r}", source="--set")
        out.append((path.strip(), load_value(value, f"--set {path.strip()}")))
    return out


def split_path(path: str) -> list:
    """``"obstacles[0].radius"`` -> ``["obstacles", 0, "radius"]``."""
    parts: list = []
    for chunk in path.replace("]", "").replace("[", ".").split("."):
        if chunk == "":
            raise ScenarioError(f"expected a dotted path like time.dt, got {path!r}", source="--set")
        parts.append(int(chunk) if chunk.isdigit() else chunk)
    return parts


def _apply_override(tree: LocatedDict, path: str, value: Any) -> None:
    parts = split_path(path)
    node: Any = tree
    origin = "--set"
    for depth, part in enumerate(parts[:-1]):
        here = ".".join(map(str, parts[:depth + 1]))
        if isinstance(node, list):
            if not isinstance(part, int) or not 0 <= part < len(node):
                raise ScenarioError(f"expected an index below {len(node)}", path=here, source=origin)
            node = node[part]
            continue
        if not isinstance(node, dict):
            raise ScenarioError("cannot set a field inside a value that is not a mapping",
                                path=here, source=origin)
        if part not in node:
            node[part] = LocatedDict()
            node.lines[part] = origin
        node = node[part]
    last = parts[-1]
    if isinstance(node, list):
        if not isinstance(last, int) or not 0 <= last < len(node):
            raise ScenarioError(f"expected an index below {len(node)}", path=path, source=origin)
        node[last] = value
        if isinstance(node, LocatedList):
            node.lines[last] = origin
    elif isinstance(node, dict):
        node[last] = value
        if isinstance(node, LocatedDict):
            node.lines[last] = origin
    else:
        raise ScenarioError("cannot set a field inside a value that is not a mapping",
                            path=path, source=origin)
    _mark(value, origin)


def _mark(value: Any, origin: str) -> None:
    if isinstance(value, LocatedDict):
        value.line = origin
        value.lines = {k: origin for k in value}
        for v in value.values():
            _mark(v, origin)
    elif isinstance(value, LocatedList):
        value.line = origin
        value.lines = [origin] * len(value)
        for v in value:
            _mark(v, origin)


