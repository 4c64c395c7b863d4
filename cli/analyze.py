"""``formation analyze``: linearised stability analysis of one design (python-control)."""

from __future__ import annotations

from pathlib import Path

import click

from formation.cli.common import NumberList, echo_json, echo_table, load, set_option

ANALYSIS_FILES = ("analysis.json", "pole_map.png", "root_locus.png", "settling.png")
"""What ``--out DIR`` writes (settling.png unless --no-settling)."""


@click.command()
@click.argument("scenario", metavar="[SCENARIO]", default="paper", required=False)
@click.option("--design", type=NumberList(), default=None,
              help="Raw design vector, comma-separated (default: the scenario's initial point).")
@click.option("--mode", default=None, metavar="MODE",
              help="Gain mode to analyse: cruise or avoidance (default: avoidance).")
@click.option("--obstacle-distance", type=float, default=None, metavar="D",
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
    from formation.analysis import report
    from formation.analysis.closedloop import AnalysisError

    loaded = load(scenario, overrides)
    if locus_gain is not None:
        from formation.analysis.closedloop import mode_index

        report.locus_variable(loaded, locus_gain, mode_index(loaded, mode))
    analysis = report.analyse(loaded, design, mode=mode, obstacle_distance=obstacle_distance,
                              starts=starts, settling=not no_settling)
    row = analysis.to_dict()
    if out is not None:
        from formation import output

        variable = locus_gain or _default_locus(loaded, analysis.point.mode)
        if variable is None:
            raise AnalysisError("--locus-gain: no design variable sets a gain of mode "
                                f"{analysis.point.mode_name!r}; name one")
        x = [analysis.design[n] for n in loaded.design.names]
        locus = report.root_locus(loaded, x, variable, mode=analysis.point.mode_name,
                                  obstacle_distance=obstacle_distance)
        out.mkdir(parents=True, exist_ok=True)
        row["root_locus"] = {"variable": variable, "values": locus["values"],
                             "poles": [[[float(p.real), float(p.imag)] for p in poles]
                                       for poles in locus["poles"]]}
        output.write_json(out / "analysis.json", row)
        output.save_figure(report.plot_pole_map(analysis), out / "pole_map.png")
        output.save_figure(report.plot_root_locus(locus, analysis), out / "root_locus.png")
        if analysis.settling is not None and analysis.settling.curves:
            output.save_figure(report.plot_settling(analysis.settling, f"{loaded.name}: remaining "
                                                    f"settling, linear against simulated"),
                               out / "settling.png")
    if as_json:
        echo_json(row)
    else:
        rows = analysis.rows()
        if out is not None:
            files = ANALYSIS_FILES if analysis.settling is not None else ANALYSIS_FILES[:3]
            rows.append(("written", f"{out}: {', '.join(files)}"))
        echo_table(rows)


def _default_locus(scenario, mode: int) -> str | None:
    for var in scenario.design.variables:
        if var.target.component == "gains" and var.target.mode == mode:
            return var.name
    return None
