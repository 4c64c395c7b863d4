"""Helpers shared by the commands: the scenario argument, ``--set``, ``--design``, output.

Commands only parse arguments, call the API and print; anything two commands
need lives here. The simulation core is imported inside functions so that
importing a command module for its ``--help`` stays cheap.
"""

from __future__ import annotations

import math

import click

scenario_argument = click.argument("scenario", metavar="SCENARIO")
"""A scenario file, or the name of a bundled scenario (``paper``)."""

set_option = click.option(
    "--set", "overrides", multiple=True, metavar="PATH=VALUE",
    help="Override a scenario field before validation, value parsed as YAML "
         "(e.g. --set time.dt=0.05). Repeatable.")


class NumberList(click.ParamType):
    """A comma-separated list of numbers, ``24.08,0.0021,66.3``, as a list of floats."""

    name = "v1,v2,..."

    def convert(self, value, param, ctx) -> list[float]:
        if isinstance(value, list):
            return value
        items = [item.strip() for item in str(value).split(",")]
        try:
            return [float(item) for item in items]
        except ValueError:
            bad = next(item for item in items if not _is_number(item))
            self.fail(f"expected comma-separated numbers like 20,30,50, got {bad!r} in {value!r}",
                      param, ctx)


def _is_number(text: str) -> bool:
    try:
        float(text)
    except ValueError:
        return False
    return True


def load(scenario: str, overrides: tuple[str, ...] = ()):
    """Load and validate a scenario with ``--set`` overrides.

    Parameters
    ----------
    scenario : str
        A file path or a bundled scenario name.
    overrides : tuple of str
        ``PATH=VALUE`` strings as given on the command line.

    Returns
    -------
    Scenario

    Raises
    ------
    ScenarioError
    """
    from formation.scenario.loading import load_scenario

    return load_scenario(scenario, overrides=list(overrides))


def constraint_option(function):
    """``--constraint METRIC>=VALUE`` (repeatable): a floor or ceiling on a metric, the same
    spelling in ``optimize`` and ``pareto``."""
    return click.option("--constraint", "constraints", multiple=True, metavar="METRIC>=VALUE",
                        help="A floor or ceiling on a metric (e.g. min_obstacle_distance>=1.6), "
                             "added to the scenario's objective.constraints. Repeatable.")(function)


def with_constraints(loaded, scenario: str, overrides: tuple[str, ...], constraints) -> object:
    """``loaded`` with ``--constraint`` items appended to its ``objective.constraints``
    (reloaded through ``--set`` so the scenario validates them); ``loaded`` itself if none."""
    import json

    from formation.studies.pareto.study import parse_constraints

    if not constraints:
        return loaded
    existing = list((loaded.tree.get("objective") or {}).get("constraints") or [])
    added = [{"metric": b.metric, **({"min": b.min} if b.min is not None else {}),
              **({"max": b.max} if b.max is not None else {})}
             for b in parse_constraints(constraints, loaded)]
    return load(scenario, (*overrides, f"objective.constraints={json.dumps(existing + added)}"))


def echo_json(value) -> None:
    """Print ``value`` as one strict JSON document on stdout."""
    from formation.output import to_json

    click.echo(to_json(value))


def format_number(value, unit: str = "") -> str:
    """``value`` to 6 significant digits with its unit (see :func:`formation.output.format_number`)."""
    from formation.output import format_number as formatted

    return formatted(value, unit)


def echo_table(rows: list[tuple[str, str]]) -> None:
    """Print ``label  value`` rows with the labels aligned."""
    width = max((len(label) for label, _ in rows), default=0)
    for label, value in rows:
        click.echo(f"{label:<{width}}  {value}")


class FiniteFloat(click.FloatRange):
    """A float option within an optional range, NaN and infinity refused (click's ``FloatRange``
    lets NaN through: every comparison with it is false)."""

    name = "number"

    def convert(self, value, param, ctx):
        number = super().convert(value, param, ctx)
        if not math.isfinite(number):
            bounds = self._describe_range() if (self.min, self.max) != (None, None) else ""
            self.fail(f"{value!r} is not a finite number" + (f" in {bounds}" if bounds else ""),
                      param, ctx)
        return number


def robust_options(command):
    """``--robust``, ``--draws``, ``--draw-seed``, ``--max-failure-rate``, ``--tie-break``: a
    statistic over draws."""
    options = [
        click.option("--robust", "robust", default=None, metavar="STAT",
                     help="Minimise a statistic over the scenario's uncertainty draws: worst, "
                          "mean, quantile:0.95 or cvar:0.1 (default: the scenario's "
                          "objective.robust, else nominal)."),
        click.option("--draws", type=click.IntRange(min=1, max=1_000_000), default=None,
                     help="Number of draws (default: the scenario's uncertainty.draws)."),
        click.option("--draw-seed", type=click.IntRange(min=0, max=2**63 - 1), default=None,
                     help="Seed of the draws (default: the scenario's uncertainty.seed)."),
        click.option("--max-failure-rate", type=FiniteFloat(min=0.0, max=1.0), default=None,
                     help="Largest share of draws that may fail (default 0)."),
        click.option("--tie-break", default=None, metavar="STAT",
                     help="A second statistic that orders designs of equal --robust statistic, "
                          "e.g. mean: worst settling times are whole steps, so many tie "
                          "(default: the scenario's objective.robust.tie_break, else none)."),
    ]
    for option in reversed(options):
        command = option(command)
    return command


CONNECT_TIMEOUT = 3.0
"""``--connect-timeout``'s default (s): a scheduler on the network answers well within it."""

WAIT_WORKERS = 60.0
"""``--wait-workers``' default (s): time to start a worker after the scheduler."""


def _keep(ctx, param, value):
    """Keep a cluster option in ``ctx.meta`` for :func:`open_executor` (commands never see it)."""
    ctx.meta[f"formation.cluster.{param.name}"] = value
    return value


def executor_options(command):
    """``--workers N`` (local processes), ``--scheduler ADDRESS`` (Dask) and how to join it:
    ``--connect-timeout``, ``--wait-workers``, ``--dashboard`` (read by :func:`open_executor`)."""
    cluster = [
        click.option("--connect-timeout", type=FiniteFloat(min=0.1, max=3600.0),
                     default=CONNECT_TIMEOUT, show_default=True, metavar="SECONDS",
                     expose_value=False, callback=_keep,
                     help="With --scheduler tcp://: seconds to reach and join the scheduler."),
        click.option("--wait-workers", type=FiniteFloat(min=0.0, max=86400.0),
                     default=WAIT_WORKERS, show_default=True, metavar="SECONDS",
                     expose_value=False, callback=_keep,
                     help="With --scheduler: seconds to wait for a first worker (at connect, "
                          "and mid-run once none is left)."),
        click.option("--dashboard", is_flag=True, expose_value=False, callback=_keep,
                     help="With --scheduler local:N: serve Dask's dashboard on 127.0.0.1 "
                          "(off by default)."),
    ]
    for option in reversed(cluster):
        command = option(command)
    command = click.option(
        "--scheduler", default=None, metavar="ADDRESS",
        help="Run on Dask: local:N starts a local cluster of N worker processes, "
             "tcp://HOST:PORT joins a running scheduler (pip install "
             "\"formation-toolkit[dask]\").")(command)
    return click.option("--workers", type=click.IntRange(min=1, max=4096), default=None,
                        help="Run on N local worker processes (default: this process, "
                             "all cores).")(command)


def open_executor(workers, scheduler, scenario=None):
    """The executor of ``--workers`` / ``--scheduler`` (close it when done), warmed for
    ``scenario``'s step loop when given.

    With ``--scheduler``, Dask's own log lines are silenced (``--debug`` shows
    them) and the cluster's status lines are printed on stderr.
    """
    from formation.execution.executors import job_for, make_executor

    ctx = click.get_current_context(silent=True)
    meta = ctx.meta if ctx is not None else {}
    if scheduler is not None and not _debugging(ctx):
        _quiet_dask()
    executor = make_executor(workers, scheduler,
                             connect_timeout=meta.get("formation.cluster.connect_timeout",
                                                      CONNECT_TIMEOUT),
                             wait_workers=meta.get("formation.cluster.wait_workers", WAIT_WORKERS),
                             dashboard=bool(meta.get("formation.cluster.dashboard", False)),
                             say=lambda line: click.echo(f"formation: {line}", err=True))
    if scenario is not None:
        import numpy as np

        try:
            executor.warm(job_for(scenario, np.empty((0, len(scenario.design)))))
        except BaseException:
            executor.close()
            raise
    return executor


def _debugging(ctx) -> bool:
    import os

    root = ctx.find_root() if ctx is not None else None
    return bool(root is not None and root.params.get("debug")) or \
        os.environ.get("FORMATION_DEBUG", "").strip() not in ("", "0")


def _quiet_dask() -> None:
    """Send distributed's log records nowhere: a lost scheduler reaches the user as one line."""
    import logging

    try:
        import distributed  # noqa: F401  (configures its loggers when imported)
    except ImportError:
        return
    names = [name for name in logging.root.manager.loggerDict
             if name.split(".")[0] in ("distributed", "tornado")]
    for name in {"distributed", *names}:       # each configured logger has handlers of its own
        logger = logging.getLogger(name)
        logger.handlers = [logging.NullHandler()]
        logger.propagate = False


# -- what the optimising commands share (optimize, compare, pareto, reproduce) ---------------

MAX_BUDGET = 10**9
"""The largest ``--budget``: a billion simulations is years of compute on one machine."""

DEFAULT_SCENARIO = "paper"
"""The scenario of ``optimize``, ``compare`` and ``pareto`` when none is given."""

method_option = click.option("--method", default="interior-point", show_default=True,
                             help="Optimiser plug-in (see 'formation plugins').")
budget_option = click.option("--budget", type=click.IntRange(min=1, max=MAX_BUDGET), default=300, show_default=True,
                             help="Largest number of evaluations (simulations).")
prefilter_option = click.option("--prefilter", type=click.Choice(["none", "stability"]), default="none",
                                show_default=True,
                                help="stability: reject designs whose linearisation is unstable "
                                     "before simulating them.")
option_option = click.option("--option", "options", multiple=True, metavar="KEY=VALUE",
                             help="Optimiser option, value parsed as YAML "
                                  "(e.g. --option pop_size=50). Repeatable.")


def parse_options(items) -> dict:
    """``KEY=VALUE`` strings to the optimiser's keyword arguments (values as YAML)."""
    from formation.errors import PluginError
    from formation.yamlio import load_value

    options = {}
    for item in items:
        key, eq, value = item.partition("=")
        if not eq or not key.strip():
            raise PluginError(f"--option: expected KEY=VALUE, got {item!r}")
        options[key.strip()] = load_value(value, f"--option {key.strip()}")
    return options


# -- what the commands that simulate several designs share (simulate, animate) ---------------

def design_labels(scenario, designs: list[list[float]]) -> list[str]:
    """The reference label of each design that equals one, else ``design K`` (1-based)."""
    labels = []
    for k, design in enumerate(designs, start=1):
        match = next((ref["label"] for ref in scenario.references
                      if len(ref["design"]) == len(design)
                      and all(abs(a - b) <= 1e-12 * max(1.0, abs(b)) for a, b in zip(design, ref["design"]))),
                     None)
        labels.append(match or f"design {k}")
    return labels
