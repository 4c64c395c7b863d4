"""``formation plugins --json``: the installed plug-ins, or one plug-in, as plain data.

The same facts as the text listing (:mod:`formation.cli.plugins_cmd`): name,
group, distribution, entry point, description or the error of a broken
plug-in, conflicts, every parameter and, for one plug-in, how to use it.
"""

from __future__ import annotations

import math


def listing(reg) -> dict:
    """``{"groups": {group: [plug-in, ...]}, "conflicts": [...]}`` of every installed plug-in."""
    from formation.registry import GROUPS

    return {"groups": {group: [plugin(reg, entry) for entry in reg.entries(group)] for group in GROUPS},
            "conflicts": list(reg.conflicts)}


def details(reg, entries) -> dict:
    """``{"plugins": [plug-in with its usage, ...]}``: every plug-in of one name."""
    return {"plugins": [plugin(reg, entry, usage=True) for entry in entries]}


def plugin(reg, entry, usage: bool = False) -> dict:
    """One plug-in: where it comes from, what it is, its parameters (and with ``usage`` its YAML)."""
    from formation.cli.plugins_cmd import conflicted, facts, first_line, yaml_example
    from formation.errors import PluginError

    document = {"name": entry.name, "group": entry.group, "distribution": entry.distribution,
                "entry_point": entry.value, "conflict": conflicted(reg, entry.group, entry.name),
                "broken": None}
    try:
        cls = entry.load()
    except PluginError:
        return {**document, "broken": str(entry.error), "description": "", "parameters": []}
    document.update(description=first_line(cls), facts=facts(entry.group, cls),
                    parameters=[parameter(p) for p in getattr(cls, "params", ())])
    if usage:
        document["usage"] = yaml_example(entry.group, entry.name, cls)
    return document


def parameter(param) -> dict:
    """A :class:`~formation.params.Param` as plain data (bounds ``null`` where open-ended)."""
    gain = param.role == "gain"
    return {"name": param.name, "unit": param.unit, "role": param.role, "kind": param.kind,
            "required": bool(param.required) and not gain,
            "default": None if gain or param.required else _plain(param.default),
            "lower": _bound(getattr(param, "lower", None)), "upper": _bound(getattr(param, "upper", None)),
            "choices": list(param.choices) if getattr(param, "choices", None) else None,
            "optional": bool(param.optional), "doc": param.doc}


def _bound(value):
    if value is None or (isinstance(value, float) and math.isinf(value)):
        return None
    return value


def _plain(value):
    if isinstance(value, (list, tuple)):
        return [_plain(v) for v in value]
    if value is None or isinstance(value, (bool, int, float, str)):
        return value
    return repr(value)
