"""``formation plugins``: every installed plug-in by group, or one plug-in's parameters."""

from __future__ import annotations

import inspect

import click


@click.command()
@click.argument("name", required=False)
@click.option("--json", "as_json", is_flag=True,
              help="Print the plug-ins (or plug-in NAME) as one JSON object.")
def plugins(name, as_json):
    """List the installed plug-ins by group, or show plug-in NAME's parameters.

    A plug-in that fails to import is listed as BROKEN with its error; two
    distributions claiming one name are listed as conflicts.

    \b
    Examples:
      formation plugins
      formation plugins ga
      formation plugins min-obstacle-clearance --json
    """
    from formation.registry import registry

    if as_json:
        from formation.cli import plugins_json
        from formation.cli.common import echo_json

        echo_json(plugins_json.listing(registry()) if name is None
                  else plugins_json.details(registry(), matching(registry(), name)))
    elif name is None:
        _echo_listing(registry())
    else:
        _echo_details(registry(), name)


def _echo_listing(reg) -> None:
    from formation.registry import GROUPS

    rows = {group: [(entry.name, entry.distribution,
                     "CONFLICT: claimed by two distributions (see conflicts below)"
                     if conflicted(reg, group, entry.name) else describe(entry))
                    for entry in reg.entries(group)]
            for group in GROUPS}
    listed = [row for group_rows in rows.values() for row in group_rows]
    name_width = max((len(row[0]) for row in listed), default=0)
    dist_width = max((len(row[1]) for row in listed), default=0)
    indent = " " * (name_width + dist_width + 6)
    for group, group_rows in rows.items():
        click.echo(f"{group}:")
        if not group_rows:
            click.echo("  (none installed)")
        for name, distribution, description in group_rows:
            click.echo(f"  {name:<{name_width}}  {distribution:<{dist_width}}  {description}".rstrip())
            summary = params_summary(reg, group, name)
            if summary:
                click.echo(f"{indent}{summary}")
    if reg.conflicts:
        click.echo("conflicts:")
        for conflict in reg.conflicts:
            click.echo(f"  {conflict}")


def conflicted(reg, group: str, name: str) -> bool:
    """Whether two distributions claim ``name`` in ``group``."""
    from formation.registry import GROUPS

    return any(f"name {name!r} in group {GROUPS.get(group, group)} " in c for c in reg.conflicts)


def params_summary(reg, group: str, name: str) -> str:
    """``parameters: gain [m/s^2] gain, reach [m] = 30.0 tunable, ...`` of one plug-in ('' if broken)."""
    from formation.errors import PluginError

    try:
        cls = reg.get(group, name)
    except PluginError:
        return ""
    params = getattr(cls, "params", ())
    if not params:
        return "parameters: none"
    return "parameters: " + ", ".join(param_brief(p) for p in params)


def param_brief(param) -> str:
    """``reach [m] = 30.0 tunable``: name, unit, default (none for gains), role unless static."""
    text = param.name
    if param.unit and param.unit != "-":
        text += f" [{param.unit}]"
    if param.role != "gain":
        text += " required" if param.required else f" = {param.default!r}"
    if param.role != "static":
        text += f" {param.role}"
    return text


def describe(entry) -> str:
    """First line of the plug-in's docstring, or ``BROKEN: <error>`` if it fails to load."""
    from formation.errors import PluginError

    try:
        obj = entry.load()
    except PluginError:
        return f"BROKEN: {entry.error}"
    return first_line(obj)


def first_line(obj) -> str:
    """First line of ``obj``'s docstring; empty if it has none."""
    doc = inspect.getdoc(obj) or ""
    return doc.splitlines()[0] if doc else ""


def matching(reg, name: str) -> list:
    """Every registered plug-in called ``name``, in group order.

    Raises
    ------
    PluginError
        No plug-in has that name (with a suggestion).
    """
    from formation.errors import PluginError
    from formation.registry import GROUPS, suggest

    matches = [entry for group in GROUPS for entry in reg.entries(group) if entry.name == name]
    if not matches:
        known = sorted({entry.name for group in GROUPS for entry in reg.entries(group)})
        raise PluginError(f"no plug-in named {name!r}{suggest(name, known)}; "
                          f"'formation plugins' lists them")
    return matches


def _echo_details(reg, name: str) -> None:
    """Every plug-in called ``name`` (a name is unique within a group) with its parameters."""
    from formation.errors import PluginError

    for index, entry in enumerate(matching(reg, name)):
        if index:
            click.echo()
        click.echo(f"{entry.name} ({entry.group}) from {entry.distribution}: {entry.value}")
        try:
            cls = entry.load()
        except PluginError:
            click.echo(f"  BROKEN: {entry.error}")
            continue
        click.echo(f"  {first_line(cls)}")
        for line in facts(entry.group, cls):
            click.echo(f"  {line}")
        _echo_params(getattr(cls, "params", ()))
        click.echo("  on the command line:" if entry.group == "optimisers" else "  in a scenario:")
        for line in yaml_example(entry.group, entry.name, cls):
            click.echo(f"    {line}")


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


def _echo_params(params) -> None:
    if not params:
        click.echo("  parameters: none")
        return
    click.echo("  parameters:")
    header = ("name", "unit", "default", "role", "allowed", "meaning")
    rows = [header] + [param_row(p) for p in params]
    widths = [max(len(row[column]) for row in rows) for column in range(len(header) - 1)]
    for row in rows:
        cells = [cell.ljust(width) for cell, width in zip(row, widths)] + [row[-1]]
        click.echo("    " + "  ".join(cells).rstrip())


def param_row(param) -> tuple[str, ...]:
    """``(name, unit, default, role, allowed values, doc)`` of a :class:`~formation.params.Param`."""
    if param.role == "gain":
        default = "(gain table)"
    else:
        default = "required" if param.required else repr(param.default)
    if param.kind == "str" and param.choices:
        allowed = " | ".join(param.choices)
    elif param.kind in ("float", "int"):
        allowed = " ".join(filter(None, [param.kind, param.interval()]))
    else:
        allowed = param.kind
    if param.optional:
        allowed += " or null"
    return param.name, param.unit, default, param.role, allowed, param.doc
