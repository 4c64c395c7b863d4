"""``formation validate``: check a scenario and summarise it in one line."""

from __future__ import annotations

import click

from formation.cli.common import echo_json, load, scenario_argument, set_option


@click.command()
@scenario_argument
@set_option
@click.option("--json", "as_json", is_flag=True, help="Print the summary as one JSON object.")
def validate(scenario, overrides, as_json):
    """Check SCENARIO (a file or a bundled name) and summarise it in one line.

    Exits 0 when it is valid; otherwise prints the first problem as
    file:line: dotted.path: message and exits 2 (with --json too: nothing
    is printed on stdout then).

    \b
    Examples:
      formation validate paper
      formation validate scenarios/v-formation.yaml --set time.dt=0.05 --json
    """
    loaded = load(scenario, overrides)
    if as_json:
        echo_json(document(loaded))
    else:
        click.echo(summary(loaded))


def document(scenario) -> dict:
    """What :func:`summary` says, as plain data (``formation validate --json``)."""
    model = scenario.model
    return {"source": scenario.source, "valid": True, "name": scenario.name,
            "agents": scenario.agents, "dim": int(model.initial_positions.shape[-1]),
            "design_variables": list(scenario.design.names), "terms": list(model.terms),
            "schedule": model.schedule.display_name(), "modes": list(scenario.modes),
            "metrics": [m.result_name for m in model.all_metrics],
            "objective": scenario.objective.metric,
            "references": [ref["label"] for ref in scenario.references],
            "uncertainty": scenario.uncertainty is not None}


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
