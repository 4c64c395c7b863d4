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
    "animate": ("formation.cli.animate:animate", "Animate the swarm as a GIF or MP4."),
    "plot": ("formation.cli.plot:plot", "Figures from a scenario: the potential field."),
    "report": ("formation.cli.report:report", "One self-contained HTML page for a run directory."),
    "evaluate": ("formation.cli.evaluate:evaluate", "A design over the scenario's uncertainty draws."),
    "fly": ("formation.cli.fly:fly", "Fly a design on RotorPy multirotors, beside the point mass."),
}
"""Command name -> (``module:function`` of the click command, short help)."""

USAGE_EXIT = 2
"""Exit code for bad input: a usage error, an invalid scenario or design."""

FAILURE_EXIT = 1
"""Exit code for a failure that is not bad input: a plug-in's bug, an unexpected error."""

DEBUG_ENV = "FORMATION_DEBUG"
"""``FORMATION_DEBUG=1`` shows the traceback of any error, like ``--debug``."""

_debug = False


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
@click.option("--debug", is_flag=True, help=f"Show the traceback of an error (or set {DEBUG_ENV}=1).")
def formation(debug: bool) -> None:
    """Design and tune swarm formation controllers that fly around obstacles.

    \b
    Examples:
      formation simulate paper --design 24.0777,0.0021,66.2946,16.8299,22.0434,50.8013
      formation optimize paper --method ga --budget 3000 --out runs/ga
      formation report runs/ga
    """
    global _debug
    _debug = _debug or debug


def main(argv: list[str] | None = None) -> int:
    """Run the ``formation`` command and return its exit code.

    Bad input (a :class:`~formation.errors.FormationError`, a click usage
    error, a file that cannot be written) prints one line
    ``formation: error: <message>`` to stderr and returns 2; a plug-in's
    failure while simulating (:class:`~formation.errors.PluginFailure`) and
    any other exception print one line and return 1. SIGINT / SIGTERM
    during a study print the best so far and return 130 / 143. No traceback
    is shown unless ``--debug`` or ``FORMATION_DEBUG=1`` is given.

    Parameters
    ----------
    argv : list of str, optional
        Arguments without the program name; ``sys.argv[1:]`` by default.

    Returns
    -------
    int
        The exit code.
    """
    import os

    global _debug
    _debug = os.environ.get(DEBUG_ENV, "").strip() not in ("", "0")
    _note_compilation()
    _quiet_float_warnings()
    from formation.cli.command_record import describe
    from formation.notices import set_command_describer

    set_command_describer(describe)
    return _run(argv)


def _quiet_float_warnings() -> None:
    """numpy's floating-point warnings (overflow, invalid value) never reach the terminal as
    extra lines: what they mean reaches the user as a result (``nan``, a failure) or as the
    one-line error that follows (``--debug`` shows them)."""
    import warnings

    if not _debug:
        warnings.filterwarnings("ignore", category=RuntimeWarning,
                                message=r".*(overflow|underflow|invalid value|divide by zero) "
                                        r"encountered")


def _note_compilation() -> None:
    """On a terminal, say so on stderr while a first run compiles the fast path's kernels.

    Terminal only, like the progress bars: pipes, files and tests (whose
    captured output may be parsed as JSON) see nothing, and the library
    itself stays silent unless a front end asks (:mod:`formation.notices`).
    """
    from formation.cli.progress import print_compile_notice, stderr_is_terminal
    from formation.notices import set_compile_notice

    if stderr_is_terminal():
        set_compile_notice(print_compile_notice)


def _run(argv) -> int:
    from formation.errors import ClusterFailure, FormationError, PluginFailure, StudyInterrupted

    try:
        code = formation.main(argv, prog_name="formation", standalone_mode=False)
    except BrokenPipeError:  # stdout closed early (formation plugins | head)
        _discard_stdout()
        return 1
    except click.exceptions.NoArgsIsHelpError as exc:
        click.echo(exc.ctx.get_help())
        return 0
    except StudyInterrupted as stop:
        return _interrupted(stop)
    except KeyboardInterrupt:
        return _fail("interrupted", 130)
    except (PluginFailure, ClusterFailure) as exc:
        return _fail(str(exc), FAILURE_EXIT, exc)
    except FormationError as exc:
        return _fail(str(exc), USAGE_EXIT, exc)
    except OSError as exc:  # a path given on the command line cannot be read or written
        where = f"{exc.filename}: " if exc.filename else ""
        return _fail(f"{where}{exc.strerror or exc}", USAGE_EXIT, exc)
    except click.UsageError as exc:
        hint = f" (see '{exc.ctx.command_path} --help')" if exc.ctx is not None else ""
        return _fail(exc.format_message() + hint, exc.exit_code)
    except click.ClickException as exc:
        return _fail(exc.format_message(), exc.exit_code)
    except click.Abort:  # click turns Ctrl-C at a prompt into Abort
        return _fail("interrupted", 130)
    except Exception as exc:  # the last guard: one line, never a traceback
        first = str(exc).splitlines()[0] if str(exc) else ""
        return _fail(f"unexpected {type(exc).__name__}: {first} (run with --debug for the traceback)",
                     FAILURE_EXIT, exc)
    return code if isinstance(code, int) else 0


def _interrupted(stop) -> int:
    """SIGINT / SIGTERM stopped a study: the best so far, where it is, how to resume."""
    result = stop.result
    if result is None or result.best_design is None:
        if stop.signum is None:     # an executor lost outside a study's records (evaluate)
            return _fail(stop.what, stop.exit_code, stop)
        return _fail(f"{stop.what} before any evaluation", stop.exit_code, stop)
    design = ",".join(f"{x:.6g}" for x in result.best_design)
    where = (f"; written to {stop.out}/result.json and best.yaml; the same command resumes"
             if stop.out is not None else "; give --out DIR to keep the records and resume")
    return _fail(f"{stop.what} after {result.evaluations} evaluations; best so far "
                 f"{result.best_objective:.6g} ({'feasible' if result.feasible else 'not feasible'}) "
                 f"at {design}{where}", stop.exit_code, stop)


def _discard_stdout() -> None:
    """Point stdout at the null device so the interpreter's final flush cannot fail again."""
    import os

    devnull = os.open(os.devnull, os.O_WRONLY)
    os.dup2(devnull, sys.stdout.fileno())


def _fail(message: str, code: int, exc: BaseException | None = None) -> int:
    if _debug and exc is not None:
        import traceback

        traceback.print_exception(exc)
    click.echo(f"formation: error: {' '.join(message.split()) if chr(10) in message else message}",
               err=True)
    return code


if __name__ == "__main__":
    sys.exit(main())
