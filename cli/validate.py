"""``formation validate``: check a scenario and summarise it in one line."""

from __future__ import annotations

import click

from formation.cli.common import load, scenario_argument, set_option


@click.command()
@scenario_argument
@set_option
def validate(scenario, overrides):
    """Check SCENARIO (a file or a bundled name) and summarise it in one line.

    Exits 0 when it is valid; otherwise prints the first problem as
    file:line: dotted.path: message and exits 2.
    """
    click.echo(summary(load(scenario, overrides)))


def summary(scenario) -> str:
    """``<source>: ok — 4 agents, 2-D, 6 design variables, 5 terms, schedule <kind>``."""
    model = scenario.model
    parts = [_count(scenario.agents, "agent"),
             f"{model.initial_positions.shape[-1]}-D",
             _count(len(scenario.design), "design variable"),
             _count(len(model.terms), "term"),
             f"schedule {model.schedule.display_name()}"]
    return f"{scenario.source}: ok — " + ", ".join(parts)


def _count(number: int, noun: str) -> str:
    return f"{number} {noun}" + ("" if number == 1 else "s")
