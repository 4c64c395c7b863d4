"""``formation plugins``: every installed plug-in by group, or one plug-in's parameters."""

from __future__ import annotations

import click

from formation.cli.plugins_json import conflicted, facts, first_line, yaml_example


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
