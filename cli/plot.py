"""``formation plot``: figures drawn from a scenario rather than a run directory."""

from __future__ import annotations

from pathlib import Path

import click

from formation.cli.common import FiniteFloat, NumberList, echo_json, load, scenario_argument, set_option


@click.group()
def plot() -> None:
    """Figures drawn from a scenario.

    \b
    Example:
      formation plot field paper --out field.png
    """


@plot.command()
@scenario_argument
@click.option("--design", type=NumberList(), default=None,
              help="Raw design vector (default: the scenario's initial point).")
@set_option
@click.option("--time", "at", type=FiniteFloat(min=0.0), default=None,
              help="Simulated time, s (default: the closest approach to an obstacle).")
@click.option("--agent", type=click.IntRange(min=1), default=1, show_default=True,
              help="The agent whose field is drawn (1-based).")
@click.option("--compare-power", "powers", type=FiniteFloat(), multiple=True, default=(1.0,), show_default=True,
              help="Exponent drawn beside the scenario's in the profile. Repeatable.")
@click.option("--out", type=click.Path(dir_okay=False, path_type=Path), required=True, metavar="FILE.png",
              help="The figure; the suffix picks the format (.png, .pdf, .svg).")
@click.option("--json", "as_json", is_flag=True, help="Print what was drawn as one JSON object.")
def field(scenario, design, overrides, at, agent, powers, out, as_json):
    """The potential an agent of SCENARIO sees around the obstacle and the formation (Fig. 2).

    The leader and the other agents are where a simulated run of the design
    had them at --time; the gains are those of the mode active then. Any
    exponent of the obstacle term: --set controller.terms.obstacle.power=2.

    \b
    Examples:
      formation plot field paper --out field.png
      formation plot field paper --set controller.terms.obstacle.power=2 --time 8 --agent 3 --out p2.png
    """
    from formation.api import simulate
    from formation.errors import DesignError
    from formation.figures.field import plot_field
    from formation.figures.paths import closest_obstacle_approach
    from formation.output import save_figure

    loaded = load(scenario, overrides)
    result = simulate(loaded, design, record=True)
    trace = result.traces[0]
    if agent > trace.positions.shape[1]:
        raise DesignError(f"--agent: expected 1 to {trace.positions.shape[1]}, got {agent}")
    if at is None:
        closest = closest_obstacle_approach(trace, loaded.model.obstacles)
        at = closest[0] if closest else float(trace.time[-1]) / 2
    elif at > trace.time[-1]:
        raise DesignError(f"--time: the run stopped at {trace.time[-1]:.1f} s, got {at:g}")
    save_figure(plot_field(loaded, result.design[0], trace, at, agent - 1, powers), out)
    report = {"scenario": loaded.name, "out": str(out), "time": at, "agent": agent,
              "design": result.row(0)["design"], "compare_powers": list(powers)}
    if as_json:
        echo_json(report)
    else:
        click.echo(f"written {out}: the potential agent {agent} sees at t = {at:.1f} s")
