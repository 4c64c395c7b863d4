"""The Python API of a stability analysis: :func:`analyze`, what ``formation analyze`` runs.

Exported as ``formation.analyze``.
"""

from __future__ import annotations

from pathlib import Path

ANALYSIS_FILES = ("analysis.json", "pole_map.png", "root_locus.png", "settling.png")
"""What :func:`analyze` writes into ``out`` (settling.png when the settling is predicted)."""


def analyze(scenario, design=None, mode=None, obstacle_distance=None, starts: int = 8,
            settling: bool = True, locus_gain: str | None = None, out=None):
    """Linearised stability analysis of one design (what ``formation analyze`` reports).

    Parameters
    ----------
    scenario : Scenario
    design : array_like, shape (n,), optional
        Raw design (default: the scenario's initial point).
    mode : str, optional
        Gain mode (default: the last, avoidance).
    obstacle_distance : float, optional
        Keep the obstacle, frozen with the leader this far from its centre.
    starts : int
        Equilibrium starts (uniqueness check).
    settling : bool
        Predict the remaining settling time (simulates the design).
    locus_gain : str, optional
        Design variable of the root locus written to ``out``.
    out : str or Path, optional
        Writes :data:`ANALYSIS_FILES`.

    Returns
    -------
    Analysis
        ``analysis.to_dict()`` is the ``--json`` document (with ``root_locus``
        when ``out`` is given); ``analysis.rows()`` the table.
    """
    from formation.scenario.loading import require_scenario
    from formation.analysis import report
    from formation.analysis.closedloop import AnalysisError, mode_index

    scenario = require_scenario(scenario)
    if locus_gain is not None:
        report.locus_variable(scenario, locus_gain, mode_index(scenario, mode))
    analysis = report.analyse(scenario, design, mode=mode, obstacle_distance=obstacle_distance,
                              starts=starts, settling=settling)
    analysis.document = analysis.to_dict()
    if out is None:
        return analysis
    from formation import output

    out = Path(out)
    variable = locus_gain or _default_locus(scenario, analysis.point.mode)
    if variable is None:
        raise AnalysisError("--locus-gain: no design variable sets a gain of mode "
                            f"{analysis.point.mode_name!r}; name one")
    x = [analysis.design[n] for n in scenario.design.names]
    locus = report.root_locus(scenario, x, variable, mode=analysis.point.mode_name,
                              obstacle_distance=obstacle_distance)
    out.mkdir(parents=True, exist_ok=True)
    analysis.document["root_locus"] = {
        "variable": variable, "values": locus["values"],
        "poles": [[[float(p.real), float(p.imag)] for p in poles] for poles in locus["poles"]]}
    output.write_json(out / "analysis.json", analysis.document)
    output.save_figure(report.plot_pole_map(analysis), out / "pole_map.png")
    output.save_figure(report.plot_root_locus(locus, analysis), out / "root_locus.png")
    if analysis.settling is not None and analysis.settling.curves:
        output.save_figure(report.plot_settling(analysis.settling, f"{scenario.name}: remaining "
                                                f"settling, linear against simulated"),
                           out / "settling.png")
    return analysis


def _default_locus(scenario, mode: int) -> str | None:
    for var in scenario.design.variables:
        if var.target.component == "gains" and var.target.mode == mode:
            return var.name
    return None
