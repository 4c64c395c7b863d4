"""``formation analyze``: linearised stability analysis of one design (python-control)."""

from __future__ import annotations

from pathlib import Path

import click

from formation.cli.common import FiniteFloat, NumberList, echo_json, echo_table, load, set_option

@click.command()
@click.argument("scenario", metavar="[SCENARIO]", default="paper", required=False)
@click.option("--design", type=NumberList(), default=None,
              help="Raw design vector, comma-separated (default: the scenario's initial point).")
@click.option("--mode", default=None, metavar="MODE",
              help="Gain mode to analyse: cruise or avoidance (default: avoidance).")
@click.option("--obstacle-distance", type=FiniteFloat(), default=None, metavar="D",
              help="Keep the obstacle, frozen with the leader D m from its centre (default: "
                   "the obstacle terms are dropped).")
@set_option
@click.option("--locus-gain", default=None, metavar="NAME",
              help="Design variable swept for the root locus (default: the first that sets a "
                   "gain of the analysed mode).")
@click.option("--starts", type=click.IntRange(1, 100), default=8, show_default=True,
              help="Equilibrium starts (uniqueness check).")
@click.option("--no-settling", is_flag=True,
              help="Skip the settling-time prediction (it simulates the design).")
@click.option("--json", "as_json", is_flag=True, help="Print the analysis as one JSON object.")
@click.option("--out", type=click.Path(file_okay=False, path_type=Path), default=None,
              metavar="DIR", help="Write analysis.json, pole_map.png, root_locus.png and "
                                 "settling.png to DIR.")
def analyze(scenario, design, mode, obstacle_distance, overrides, locus_gain, starts, no_settling,
            as_json, out):
    """Linearised stability analysis of a design on SCENARIO (default: paper).

    Finds the formation's equilibrium in the leader's frame for the gains of
    MODE, linearises the closed loop there (analytic term Jacobians,
    checked against control.linearize of the nonlinear system), and reports
    the poles, damping, the slowest mode (the rotation mode of a
    rotation-invariant formation is neutral, not unstable), the verdict in
    continuous time and as sampled at the scenario's step, the loop margins
    at agent 1's x-acceleration input, and the linear model's prediction of
    the remaining settling time after the obstacle against the simulation's.

    \b
    Examples:
      formation analyze paper --design 24.0777,0.0021,66.2946,16.8299,22.0434,50.8013 --out runs/analyze
      formation analyze paper --mode cruise --obstacle-distance 40 --no-settling --json
    """
    from formation.studies.stability import ANALYSIS_FILES, analyze as run_analysis

    loaded = load(scenario, overrides)
    analysis = run_analysis(loaded, design, mode, obstacle_distance, starts, not no_settling,
                            locus_gain, out)
    if as_json:
        echo_json(analysis.document)
    else:
        rows = analysis.rows()
        if out is not None:
            files = ANALYSIS_FILES if analysis.settling is not None else ANALYSIS_FILES[:3]
            rows.append(("written", f"{out}: {', '.join(files)}"))
        echo_table(rows)
