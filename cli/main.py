"""The ``formation`` command: a click group whose commands are imported on demand.

Adding a command is one entry in :data:`COMMANDS`: its name, the
``module:function`` of the click command, and the short help shown by
``formation --help`` (kept here so the listing imports no command module).

Nothing heavy (numpy, the simulation core, matplotlib) is imported at the top
of this module, so ``formation --help`` stays fast.
"""

from __future__ import annotations

import importlib
import sys

import click

COMMANDS: dict[str, tuple[str, str]] = {
    "simulate": ("formation.cli.simulate:simulate", "Simulate one design vector on a scenario."),
    "validate": ("formation.cli.validate:validate", "Check a scenario and summarise it."),
    "plugins": ("formation.cli.plugins_cmd:plugins", "List the installed plug-ins."),
    "optimize": ("formation.cli.optimize:optimize", "Tune a scenario's design vector."),
    "compare": ("formation.cli.compare:compare", "Run several optimisers on the same budget and seeds."),
    "reproduce": ("formation.cli.reproduce:reproduce", "The paper's study in one command."),
    "analyze": ("formation.cli.analyze:analyze", "Linearised stability analysis of a design."),
    "pareto": ("formation.cli.pareto:pareto", "Settling time against clearance: the Pareto front."),
}
"""Command name -> (``module:function`` of the click command, short help)."""

USAGE_EXIT = 2
"""Exit code for bad input: a usage error, an invalid scenario or design."""


class LazyGroup(click.Group):
    """A click group that imports a command's module only when the command is used.

    Parameters
    ----------
    lazy_commands : dict of str to (str, str)
        Command name -> (``module:function``, short help).
    """

    def __init__(self, *args, lazy_commands: dict[str, tuple[str, str]], **kwargs):
        super().__init__(*args, **kwargs)
        self.lazy_commands = lazy_commands

    def list_commands(self, ctx: click.Context) -> list[str]:
        return list(self.lazy_commands)

    def get_command(self, ctx: click.Context, name: str) -> click.Command | None:
        if name not in self.lazy_commands:
            return None
        module_name, _, attribute = self.lazy_commands[name][0].partition(":")
        return getattr(importlib.import_module(module_name), attribute)

    def resolve_command(self, ctx: click.Context, args: list[str]):
        name = args[0] if args else ""
        if name and not name.startswith("-") and name not in self.lazy_commands:
            ctx.fail(f"no such command {name!r}{_suggestion(name, self.lazy_commands)}; "
                     f"commands: {', '.join(self.lazy_commands)}")
        return super().resolve_command(ctx, args)

    def format_commands(self, ctx: click.Context, formatter: click.HelpFormatter) -> None:
        rows = [(name, short_help) for name, (_, short_help) in self.lazy_commands.items()]
        if rows:
            with formatter.section("Commands"):
                formatter.write_dl(rows)


def _suggestion(name: str, known) -> str:
    import difflib

    close = difflib.get_close_matches(name, list(known), n=1, cutoff=0.6)
    return f" (did you mean {close[0]!r}?)" if close else ""


@click.group(cls=LazyGroup, lazy_commands=COMMANDS,
             context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(package_name="formation-toolkit", prog_name="formation")
def formation() -> None:
    """Design and tune swarm formation controllers that fly around obstacles."""


def main(argv: list[str] | None = None) -> int:
    """Run the ``formation`` command and return its exit code.

    Bad input (a :class:`~formation.errors.FormationError`, a click usage
    error, a file that cannot be written) prints one line
    ``formation: error: <message>`` to stderr and returns 2; any other
    exception prints one line and returns 1. No traceback is shown.

    Parameters
    ----------
    argv : list of str, optional
        Arguments without the program name; ``sys.argv[1:]`` by default.

    Returns
    -------
    int
        The exit code.
    """
    from formation.errors import FormationError

    try:
        code = formation.main(argv, prog_name="formation", standalone_mode=False)
    except BrokenPipeError:  # stdout closed early (formation plugins | head)
        _discard_stdout()
        return 1
    except click.exceptions.NoArgsIsHelpError as exc:
        click.echo(exc.ctx.get_help())
        return 0
    except FormationError as exc:
        return _fail(str(exc), USAGE_EXIT)
    except OSError as exc:  # a path given on the command line cannot be read or written
        where = f"{exc.filename}: " if exc.filename else ""
        return _fail(f"{where}{exc.strerror or exc}", USAGE_EXIT)
    except click.UsageError as exc:
        hint = f" (see '{exc.ctx.command_path} --help')" if exc.ctx is not None else ""
        return _fail(exc.format_message() + hint, exc.exit_code)
    except click.ClickException as exc:
        return _fail(exc.format_message(), exc.exit_code)
    except click.Abort:
        return _fail("aborted", 1)
    except Exception as exc:  # the last guard: one line, never a traceback
        return _fail(f"unexpected {type(exc).__name__}: {exc}", 1)
    return code if isinstance(code, int) else 0


def _discard_stdout() -> None:
    """Point stdout at the null device so the interpreter's final flush cannot fail again."""
    import os

    devnull = os.open(os.devnull, os.O_WRONLY)
    os.dup2(devnull, sys.stdout.fileno())


def _fail(message: str, code: int) -> int:
    click.echo(f"formation: error: {message}", err=True)
    return code


if __name__ == "__main__":
    sys.exit(main())
