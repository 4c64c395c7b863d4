"""``formation plugins --json``: the installed plug-ins, or one plug-in, as plain data.

The same facts as the text listing (:mod:`formation.cli.plugins_cmd`, which takes the shared
helpers from here: ``conflicted``, ``facts``, ``first_line``, ``yaml_example``): name,
group, distribution, entry point, description or the error of a broken
plug-in, conflicts, every parameter and, for one plug-in, how to use it.
"""

from __future__ import annotations

import inspect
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


def conflicted(reg, group: str, name: str) -> bool:
    """Whether two distributions claim ``name`` in ``group``."""
    from formation.registry import GROUPS

    return any(f"name {name!r} in group {GROUPS.get(group, group)} " in c for c in reg.conflicts)



def first_line(obj) -> str:
    """First line of ``obj``'s docstring; empty if it has none."""
    doc = inspect.getdoc(obj) or ""
    return doc.splitlines()[0] if doc else ""



def facts(group: str, cls) -> list[str]:
    """What a plug-in of ``group`` declares besides its parameters (modes, result, reason...)."""
    if group == "schedules":
        return [f"modes: {', '.join(cls.modes)} (the first is active at the start)"]
    if group == "checks":
        return [f"failure reason: {cls.reason!r}"]
    if group == "metrics":
        kind = "settling metric (goes in settling:)" if getattr(cls, "stops", False) else "metric"
        return [f"{kind}: result {cls.result_name!r} [{cls.unit}], better: {cls.sense}"]
    if group == "optimisers":
        return [f"local: {'yes' if cls.local else 'no'}, handles constraints itself: "
                f"{'yes' if cls.sees_constraints else 'no'}"]
    return []



def yaml_example(group: str, name: str, cls) -> list[str]:
    """Lines of YAML (or a command) that use plug-in ``name`` of ``group``, required fields filled."""
    params = getattr(cls, "params", ())
    fields = "".join(f", {p.name}: ..." for p in params if p.role != "gain" and p.required)
    gains = [p.name for p in params if p.role == "gain"]
    if group == "optimisers":
        options = [f" --option {p.name}={_scalar(p.default)}" for p in params if not p.required]
        return [f"formation optimize SCENARIO --method {name}" + "".join(options[:1])]
    if group == "terms":
        term_id = name.replace("-", "_")
        if len(gains) == 1:
            table = f"{term_id}: 1.0"
        else:
            table = f"{term_id}: {{" + ", ".join(f"{g}: 1.0" for g in gains) + "}"
        lines = [f"controller.terms.{term_id}: {{kind: {name}{fields}}}"]
        if gains:
            lines.append(f"controller.gains.MODE.{table}")
        tunable = [p.name for p in params if p.role in ("gain", "tunable")]
        lines += [f"design sets: controller.gains.MODE.{term_id}" + (f".{g}" if len(gains) > 1 else "")
                  for g in gains]
        lines += [f"design sets: controller.terms.{term_id}.{p.name}" for p in params
                  if p.role == "tunable"]
        return lines if tunable else lines[:2]
    place = {"dynamics": "dynamics", "leaders": "leader", "obstacles": "obstacles[i]",
             "limits": "limits", "checks": "checks[i]", "schedules": "controller.schedule",
             "filters": "controller.filter",
             "metrics": "settling" if getattr(cls, "stops", False) else "metrics[i]"}[group]
    lines = [f"{place}: {{kind: {name}{fields}}}"]
    prefix = {"schedules": "controller.schedule", "filters": "controller.filter",
              "metrics": "settling", "dynamics": "dynamics", "obstacles": "obstacles[i]"}.get(group)
    if prefix and (group != "metrics" or getattr(cls, "stops", False)):
        lines += [f"design sets: {prefix}.{p.name}" for p in params if p.role == "tunable"]
    return lines



def _scalar(value) -> str:
    """A default as YAML writes it (``null``, ``true``, ``0.25``)."""
    import yaml

    return yaml.safe_dump(value, default_flow_style=True).strip().removesuffix("...").strip()
