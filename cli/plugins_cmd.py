"""``formation plugins``: every installed plug-in by group, or one plug-in's parameters."""

from __future__ import annotations

import inspect

import click


@click.command()
@click.argument("name", required=False)
def plugins(name):
    """List the installed plug-ins by group, or show plug-in NAME's parameters.

    A plug-in that fails to import is listed as BROKEN with its error; two
    distributions claiming one name are listed as conflicts.
    """
    from formation.registry import registry

    if name is None:
        _echo_listing(registry())
    else:
        _echo_details(registry(), name)


def _echo_listing(reg) -> None:
    from formation.registry import GROUPS

    rows = {group: [(entry.name, entry.distribution, describe(entry)) for entry in reg.entries(group)]
            for group in GROUPS}
    listed = [row for group_rows in rows.values() for row in group_rows]
    name_width = max((len(row[0]) for row in listed), default=0)
    dist_width = max((len(row[1]) for row in listed), default=0)
    for group, group_rows in rows.items():
        click.echo(f"{group}:")
        if not group_rows:
            click.echo("  (none installed)")
        for name, distribution, description in group_rows:
            click.echo(f"  {name:<{name_width}}  {distribution:<{dist_width}}  {description}".rstrip())
    if reg.conflicts:
        click.echo("conflicts:")
        for conflict in reg.conflicts:
            click.echo(f"  {conflict}")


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


def _echo_details(reg, name: str) -> None:
    """Every plug-in called ``name`` (a name is unique within a group) with its parameters."""
    from formation.errors import PluginError
    from formation.registry import GROUPS, suggest

    matches = [entry for group in GROUPS for entry in reg.entries(group) if entry.name == name]
    if not matches:
        known = sorted({entry.name for group in GROUPS for entry in reg.entries(group)})
        raise PluginError(f"no plug-in named {name!r}{suggest(name, known)}; "
                          f"'formation plugins' lists them")
    for index, entry in enumerate(matches):
        if index:
            click.echo()
        click.echo(f"{entry.name} ({entry.group}) from {entry.distribution}: {entry.value}")
        try:
            cls = entry.load()
        except PluginError:
            click.echo(f"  BROKEN: {entry.error}")
            continue
        click.echo(f"  {first_line(cls)}")
        _echo_params(getattr(cls, "params", ()))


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
