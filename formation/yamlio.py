"""A strict YAML loader that remembers where every value came from.

Differences from PyYAML's ``safe_load``:

- a duplicate key in a mapping is an error naming both lines;
- numbers follow YAML 1.2: ``1e-3`` and ``.5`` are floats, not strings;
- only ``true``/``false`` are booleans (``yes``, ``no``, ``on``, ``off`` stay strings);
- mappings and lists come back as :class:`Located` containers whose
  ``where(key)`` gives the 1-based line of an entry, so validation errors can
  say ``file:line: dotted.path: what was expected``.
"""

from __future__ import annotations

import re
from typing import Any

import yaml

from .errors import ScenarioError


class LocatedDict(dict):
    """A dict that knows the line of itself and of each of its keys."""

    line: int | None = None

    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        self.lines: dict[Any, int] = {}

    def where(self, key) -> int | None:
        return self.lines.get(key, self.line)


class LocatedList(list):
    """A list that knows the line of itself and of each item."""

    line: int | None = None

    def __init__(self, *args):
        super().__init__(*args)
        self.lines: list[int] = []

    def where(self, index) -> int | None:
        if isinstance(index, int) and 0 <= index < len(self.lines):
            return self.lines[index]
        return self.line


_FLOAT = re.compile(r"""^(?:[-+]?(?:\d[\d_]*)?\.?\d[\d_]*(?:[eE][-+]?\d+)?
                        |[-+]?\d[\d_]*\.(?:[eE][-+]?\d+)?
                        |[-+]?\.(?:inf|Inf|INF)
                        |\.(?:nan|NaN|NAN))$""", re.X)
_BOOL = re.compile(r"^(?:true|True|TRUE|false|False|FALSE)$")


class StrictLoader(yaml.SafeLoader):
    """SafeLoader with YAML 1.2 numbers and booleans, no duplicate keys, line marks."""


# Replace YAML 1.1's implicit resolvers for bool and float by YAML 1.2's.
StrictLoader.yaml_implicit_resolvers = {
    key: [(tag, rx) for tag, rx in resolvers
          if tag not in ("tag:yaml.org,2002:bool", "tag:yaml.org,2002:float")]
    for key, resolvers in yaml.SafeLoader.yaml_implicit_resolvers.copy().items()
}
StrictLoader.add_implicit_resolver("tag:yaml.org,2002:bool", _BOOL, list("tTfF"))
StrictLoader.add_implicit_resolver("tag:yaml.org,2002:float", _FLOAT, list("-+0123456789."))


def _construct_float(loader, node):
    text = loader.construct_scalar(node).replace("_", "")
    lowered = text.lower()
    if lowered.endswith(".inf"):
        return float("-inf") if lowered.startswith("-") else float("inf")
    if lowered == ".nan":
        return float("nan")
    return float(text)


def _stack(loader) -> list:
    """Keys and indices from the document root to the node being built (for messages)."""
    stack = getattr(loader, "_located_path", None)
    if stack is None:
        stack = loader._located_path = []
    return stack


def _dotted(parts) -> str:
    out = ""
    for part in parts:
        out += f"[{part}]" if isinstance(part, int) else (f".{part}" if out else str(part))
    return out


def _construct_mapping(loader, node):
    loader.flatten_mapping(node)
    result = LocatedDict()
    result.line = node.start_mark.line + 1
    stack = _stack(loader)
    for key_node, value_node in node.value:
        key = loader.construct_object(key_node, deep=True)
        line = key_node.start_mark.line + 1
        try:
            hash(key)
        except TypeError:
            raise ScenarioError("mapping keys must be plain scalars", path=_dotted(stack),
                                line=line) from None
        if key in result:
            raise ScenarioError(f"duplicate key {key!r} (first given on line {result.lines[key]})",
                                path=_dotted([*stack, key]), line=line)
        stack.append(key)
        try:
            result[key] = loader.construct_object(value_node, deep=True)
        finally:
            stack.pop()
        result.lines[key] = line
    return result


def _construct_sequence(loader, node):
    stack = _stack(loader)
    result = LocatedList()
    for index, child in enumerate(node.value):
        stack.append(index)
        try:
            result.append(loader.construct_object(child, deep=True))
        finally:
            stack.pop()
    result.line = node.start_mark.line + 1
    result.lines = [child.start_mark.line + 1 for child in node.value]
    return result


StrictLoader.add_constructor("tag:yaml.org,2002:float", _construct_float)
StrictLoader.add_constructor(yaml.resolver.BaseResolver.DEFAULT_MAPPING_TAG, _construct_mapping)
StrictLoader.add_constructor(yaml.resolver.BaseResolver.DEFAULT_SEQUENCE_TAG, _construct_sequence)


def load_text(text: str, source: str = "<string>") -> Any:
    """Parse YAML text strictly.

    Raises
    ------
    ScenarioError
        On a syntax error or duplicate key, with ``source`` and the line.
    """
    try:
        return yaml.load(text, Loader=StrictLoader)  # noqa: S506 - StrictLoader is a SafeLoader
    except ScenarioError as exc:
        exc.source = source
        raise
    except yaml.MarkedYAMLError as exc:
        mark = exc.problem_mark or exc.context_mark
        line = mark.line + 1 if mark else None
        what = exc.problem or exc.context or "invalid YAML"
        raise ScenarioError(f"YAML syntax error: {what}", source=source, line=line) from None
    except yaml.YAMLError as exc:
        raise ScenarioError(f"YAML error: {exc}", source=source) from None


def load_value(text: str, source: str) -> Any:
    """Parse one ``--set`` value as YAML (``0.2``, ``[1, 2]``, ``null``, ``zoh``)."""
    if text.strip() == "":
        return ""
    return load_text(text, source)
