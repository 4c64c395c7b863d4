"""Helpers shared by the commands: the scenario argument, ``--set``, ``--design``, output.

Commands only parse arguments, call the API and print; anything two commands
need lives here. The simulation core is imported inside functions so that
importing a command module for its ``--help`` stays cheap.
"""

from __future__ import annotations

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
    from formation.scenario import load_scenario

    return load_scenario(scenario, overrides=list(overrides))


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
