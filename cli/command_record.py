"""What ``command.json`` records of a ``formation`` command: the line as typed (defaults left
out) and its parameters, read from click's context. Registered with the library through
:func:`formation.notices.set_command_describer` (the library never imports click)."""

from __future__ import annotations

from pathlib import Path


def describe() -> dict | None:
    """``{"command", "params"}`` of the running command, ``None`` outside one."""
    import click

    ctx = click.get_current_context(silent=True)
    if ctx is None:
        return None
    return {"command": command_line(ctx), "params": {k: _plain(v) for k, v in ctx.params.items()}}


def command_line(ctx) -> str:
    """``formation optimize paper --method ga --budget 200 --out DIR``: what reproduces ``ctx``."""
    import shlex

    from click.core import ParameterSource

    words = ctx.command_path.split()
    for param in ctx.command.params:
        value = ctx.params.get(param.name)
        if ctx.get_parameter_source(param.name) in (ParameterSource.DEFAULT, None) or value is None:
            continue
        if param.param_type_name == "argument":
            words.append(str(value))
            continue
        flag = max(param.opts, key=len)
        if getattr(param, "is_flag", False):
            words += [flag] if value else []
            continue
        for item in (value if getattr(param, "multiple", False) else [value]):
            words += [flag, _word(item)]
    return " ".join(shlex.quote(w) for w in words)


def _plain(value):
    if isinstance(value, Path):
        return str(value)
    if isinstance(value, (list, tuple)):
        return [_plain(v) for v in value]
    return value


def _word(value) -> str:
    if isinstance(value, (list, tuple)):
        return ",".join(repr(v) if isinstance(v, float) else str(v) for v in value)
    return str(value)
