"""A strict YAML loader that remembers where every value came from.

Differences from PyYAML's ``safe_load``:

- a duplicate key in a mapping is an error naming both lines;
- numbers follow YAML 1.2: ``1e-3`` and ``.5`` are floats, not strings;
- only ``true``/``false`` are booleans (``yes``, ``no``, ``on``, ``off`` stay strings);
- mappings and lists come back as :class:`Located` containers whose
  ``where(key)`` gives the 1-based line of an entry, so validation errors can
  say ``file:line: dotted.path: what was expected``;
- hostile input is refused in one line before it can cost time or memory:
  files are read as bytes and must be UTF-8 (a BOM is tolerated) and at most
  :data:`MAX_BYTES` long; characters YAML forbids (NUL, other control
  characters) are named with their line and byte offset; nesting deeper than
  :data:`MAX_DEPTH` and documents of more than :data:`MAX_NODES` values
  (aliases expanded: an alias bomb) are refused from the composed node graph,
  before any value is built.

libyaml's C parser is used when PyYAML was built with it: its nodes carry the
same line marks, and it parses a large file some ten times faster than the
pure-Python parser, which remains the fallback.
"""

from __future__ import annotations

import os
import re
import stat
from pathlib import Path
from typing import Any

import yaml

from formation.errors import ScenarioError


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

if getattr(yaml, "__with_libyaml__", False):
    from yaml.cyaml import CParser

    class CStrictLoader(CParser, yaml.constructor.SafeConstructor, yaml.resolver.Resolver):
        """:class:`StrictLoader` on libyaml's C parser: the same resolvers, constructors and line marks."""

        def __init__(self, stream):
            CParser.__init__(self, stream)
            yaml.constructor.SafeConstructor.__init__(self)
            yaml.resolver.Resolver.__init__(self)

    CStrictLoader.yaml_implicit_resolvers = StrictLoader.yaml_implicit_resolvers
    CStrictLoader.yaml_constructors = dict(StrictLoader.yaml_constructors)
    _Loader = CStrictLoader
else:  # pragma: no cover - PyYAML built without libyaml
    _Loader = StrictLoader


MAX_BYTES = 10 * 2**20
"""Largest scenario file read (10 MiB); ``FORMATION_MAX_SCENARIO_BYTES`` overrides it."""

MAX_DEPTH = 64
"""Deepest nesting of mappings and lists accepted (a scenario needs about six)."""

MAX_NODES = 1_000_000
"""Most nodes a document may hold once its aliases are expanded."""

_FORBIDDEN = re.compile("[^\x09\x0A\x0D\x20-\x7E\x85\xA0-\uD7FF\uE000-\uFFFD\U00010000-\U0010FFFF]")
_UTF16_32_BOMS = {b"\xff\xfe\x00\x00": "UTF-32", b"\x00\x00\xfe\xff": "UTF-32",
                  b"\xff\xfe": "UTF-16", b"\xfe\xff": "UTF-16"}


def max_bytes() -> int:
    """The size limit in force (:data:`MAX_BYTES` or ``FORMATION_MAX_SCENARIO_BYTES``)."""
    given = os.environ.get("FORMATION_MAX_SCENARIO_BYTES", "").strip()
    if not given:
        return MAX_BYTES
    try:
        limit = int(given)
    except ValueError:
        raise ScenarioError(f"FORMATION_MAX_SCENARIO_BYTES: expected a number of bytes, got {given!r}") from None
    if limit <= 0:
        raise ScenarioError(f"FORMATION_MAX_SCENARIO_BYTES: expected a positive number of bytes, got {limit}")
    return limit


def read_file(path: str | Path) -> str:
    """The text of a YAML file: a regular file, within the size limit, UTF-8.

    Raises
    ------
    ScenarioError
        Naming the file, and what it is instead (a directory, a device, too
        large, not UTF-8 at byte N).
    """
    source = str(path)
    try:
        mode = os.stat(path).st_mode
    except OSError as exc:
        raise ScenarioError(f"cannot read it ({exc.strerror or exc})", source=source) from None
    if stat.S_ISDIR(mode):
        raise ScenarioError("expected a YAML file, got a directory", source=source)
    if not stat.S_ISREG(mode):
        kind = "a FIFO" if stat.S_ISFIFO(mode) else "a socket" if stat.S_ISSOCK(mode) else "a device"
        raise ScenarioError(f"expected a YAML file, got {kind}", source=source)
    limit = max_bytes()
    try:
        with open(path, "rb") as stream:
            data = stream.read(limit + 1)
    except OSError as exc:
        raise ScenarioError(f"cannot read it ({exc.strerror or exc})", source=source) from None
    if len(data) > limit:
        raise ScenarioError(f"larger than the limit of {limit} bytes; set FORMATION_MAX_SCENARIO_BYTES "
                            f"to read it anyway", source=source)
    return decode(data, source)


def decode(data: bytes, source: str) -> str:
    """UTF-8 bytes (an initial BOM dropped) to text, or one line naming the first bad byte."""
    for bom, name in _UTF16_32_BOMS.items():
        if data.startswith(bom):
            raise ScenarioError(f"the file is {name} text; save it as UTF-8", source=source, line=1)
    try:
        return data.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        line = data.count(b"\n", 0, exc.start) + 1
        raise ScenarioError(f"byte offset {exc.start}: not UTF-8 text (byte 0x{data[exc.start]:02x}); "
                            f"save the file as UTF-8", source=source, line=line) from None


def _check_characters(text: str, source: str) -> None:
    bad = _FORBIDDEN.search(text)
    if bad is not None:
        offset = len(text[:bad.start()].encode("utf-8", "surrogatepass"))
        line = text.count("\n", 0, bad.start()) + 1
        raise ScenarioError(f"byte offset {offset}: character U+{ord(bad.group()):04X} is not allowed in "
                            f"YAML", source=source, line=line)


def _check_shape(node, source: str) -> None:
    """Refuse deep nesting and alias bombs from the composed node graph, before any value is built.

    An iterative walk (no recursion), each node's expanded size computed once
    even when aliases share it.
    """
    sizes: dict[int, int] = {}
    stack = [(node, 1, False)]
    while stack:
        current, depth, expanded = stack.pop()
        children = _children(current)
        if not expanded:
            if depth > MAX_DEPTH:
                raise ScenarioError(f"nested deeper than {MAX_DEPTH} levels", source=source,
                                    line=current.start_mark.line + 1)
            if id(current) in sizes:
                continue
            stack.append((current, depth, True))
            stack.extend((child, depth + 1, False) for child in children if id(child) not in sizes)
            continue
        sizes[id(current)] = 1 + sum(sizes[id(child)] for child in children)
        if sizes[id(current)] > MAX_NODES:
            raise ScenarioError(f"holds more than {MAX_NODES:,} values once its aliases are expanded",
                                source=source, line=current.start_mark.line + 1)


def _children(node) -> list:
    if isinstance(node, yaml.MappingNode):
        return [item for pair in node.value for item in pair]
    if isinstance(node, yaml.SequenceNode):
        return list(node.value)
    return []


def load_text(text: str, source: str = "<string>") -> Any:
    """Parse YAML text strictly.

    Raises
    ------
    ScenarioError
        On a syntax error or duplicate key, with ``source`` and the line.
    """
    if not isinstance(text, str):
        raise ScenarioError(f"expected YAML text, got {type(text).__name__}", source=source)
    try:
        _check_characters(text, source)
        return _load(text, source)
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


def _load(text: str, source: str) -> Any:
    loader = _Loader(text)
    try:
        node = loader.get_single_node()
        if node is None:
            return None
        _check_shape(node, source)
        return loader.construct_document(node)
    finally:
        loader.dispose()


def load_value(text: str, source: str) -> Any:
    """Parse one ``--set`` value as YAML (``0.2``, ``[1, 2]``, ``null``, ``zoh``)."""
    if text.strip() == "":
        return ""
    return load_text(text, source)
