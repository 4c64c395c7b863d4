"""One self-contained HTML page for a run directory (``formation report DIR``).

Works on what ``simulate``, ``optimize``, ``compare``, ``reproduce`` and
``pareto`` write with ``--out``. The page holds the command, the versions,
the resolved scenario, the results table (every number taken from the
run's JSON; each cell carries the exact value in ``data-value``), every
figure of the directory embedded as a ``data:`` URI, and a safety summary
(closest approaches and when, saturation, peak speed against the limit, and
when the safety filter acted).

The safety summary comes from ``safety.json`` when the command wrote one;
for a ``simulate`` directory it is computed from ``result.json`` (values)
and ``trajectory.npz`` (times); otherwise the best (or knee) design is
simulated again and the page says so.
"""

from __future__ import annotations

import base64
import html
import json
from dataclasses import dataclass, field
from pathlib import Path

from formation.errors import ReportError, RunFileError
from formation.runs.files import entries, read_bytes, read_json, read_text, regular

KINDS = {"simulate.json": "simulate (several designs)", "compare.json": "compare",
         "reproduce.json": "reproduce", "pareto.json": "pareto"}
"""Marker file -> kind of run directory (checked in this order, then optimize and simulate)."""


@dataclass
class RunDirectory:
    """What the report reads from a run directory.

    Attributes
    ----------
    path : Path
    kind : str
        ``simulate``, ``simulate (several designs)``, ``optimize``, ``compare``, ``reproduce``, ``pareto``.
    results : dict or list
        The run's main JSON (``result.json``, ``compare.json``, ...).
    results_file : str
    command : dict or None
        ``command.json`` (command, params, versions), when written.
    scenario_file : Path or None
        The resolved scenario.
    figures : list of Path
        Every PNG of the directory and its subdirectories, sorted.
    """

    path: Path
    kind: str
    results: object
    results_file: str
    command: dict | None
    scenario_file: Path | None
    figures: list = field(default_factory=list)


def read_run(path: Path) -> RunDirectory:
    """Recognise and read the run directory ``path``; :class:`ReportError` if it is none."""
    path = Path(path)
    if not path.is_dir():
        raise ReportError(f"RUN_DIR: {str(path)!r} is not a directory")
    kind, results_file = None, None
    for name, label in KINDS.items():
        if (path / name).exists():
            kind, results_file = label, name
            break
    if kind is None and (path / "result.json").exists():
        kind = "optimize" if (path / "run.json").exists() else "simulate"
        results_file = "result.json"
    if kind is None:
        raise ReportError(f"RUN_DIR: {str(path)!r} holds none of result.json, simulate.json, "
                          "compare.json, reproduce.json, pareto.json (written by a command's --out)")
    results = read_json(path / results_file, list if results_file == "simulate.json" else dict)
    if results_file == "simulate.json":
        entries(results, path / results_file)
    command = read_json(path / "command.json") if (path / "command.json").exists() else None
    figures = sorted((p for p in path.rglob("*.png") if regular(p)),
                     key=lambda p: (len(p.relative_to(path).parts), str(p)))
    return RunDirectory(path, kind, results, results_file, command, _scenario_file(path, kind, results),
                        figures)


def _scenario_file(path: Path, kind: str, results) -> Path | None:
    candidates = [path / "scenario.yaml", path / "best.yaml"]
    candidates += sorted(path.glob("*/scenario.yaml")) + sorted(path.glob("*/*/scenario.yaml"))
    knee = results.get("knee") if kind == "pareto" and isinstance(results, dict) else None
    if knee is not None:
        if not isinstance(knee, int) or isinstance(knee, bool) or knee < 0:
            raise RunFileError(f"{path / 'pareto.json'}: knee: expected the index of a front point "
                               f"(an int >= 0) or null, got {knee!r}")
        candidates.insert(0, path / f"front-{knee:03d}.yaml")
    return next((c for c in candidates if regular(c)), None)


# -- safety ------------------------------------------------------------------------------

def safety_sections(run: RunDirectory) -> list[tuple[str, dict, str]]:
    """``(title, summary, provenance)`` for each safety summary of the run (computed once per
    :class:`RunDirectory`: a pareto run's is a simulation)."""
    if getattr(run, "_safety", None) is None:
        run._safety = _safety_sections(run)
    return run._safety


def _safety_sections(run: RunDirectory) -> list[tuple[str, dict, str]]:
    sections = []
    for file in sorted(run.path.rglob("safety.json")):
        summary = read_json(file)
        where = file.parent.relative_to(run.path)
        sections.append((f"{summary.get('label', 'best design')} ({where})" if str(where) != "."
                         else summary.get("label", "best design"), summary, f"{file.relative_to(run.path)}"))
    if sections:
        return sections
    for result in sorted(run.path.rglob("result.json")):
        if regular(result.parent / "trajectory.npz"):
            sections.append(_from_trajectory(result.parent, run.path))
    if sections or run.kind != "pareto" or run.scenario_file is None:
        return sections
    return [_resimulated(run.scenario_file, "knee design", run.path)]


def _from_trajectory(directory: Path, root: Path) -> tuple[str, dict, str]:
    import numpy as np

    from formation.engine.data import Trace
    from formation.figures.safety import safety_summary
    from formation.scenario.loading import load_scenario

    row = read_json(directory / "result.json")
    trace = Trace(**_arrays(directory / "trajectory.npz"))
    scenario = load_scenario(directory / "scenario.yaml")
    where = directory.relative_to(root)
    title = "this design" if str(where) == "." else str(where)
    return (title, safety_summary(trace, scenario, row),
            f"values from {where / 'result.json'}, times from {where / 'trajectory.npz'}")


def _arrays(path: Path) -> dict:
    """The arrays of a ``trajectory.npz`` (a regular file within the limit, a whole archive)."""
    import io
    import zipfile

    import numpy as np

    try:
        with np.load(io.BytesIO(read_bytes(path)), allow_pickle=False) as data:
            return {name: data[name] for name in data.files}
    except (zipfile.BadZipFile, OSError, ValueError, EOFError) as exc:
        raise RunFileError(f"{path}: not a whole trajectory archive ({exc})") from None


def _resimulated(scenario_file: Path, label: str, root: Path) -> tuple[str, dict, str]:
    from formation.api import simulate
    from formation.figures.safety import safety_summary
    from formation.scenario.loading import load_scenario

    scenario = load_scenario(scenario_file)
    result = simulate(scenario, None, record=True)
    return (label, safety_summary(result.traces[0], scenario, result.row(0)),
            f"simulated again by the report from {scenario_file.relative_to(root)}")


# -- HTML ------------------------------------------------------------------------------

STYLE = """
body{font-family:system-ui,sans-serif;max-width:1100px;margin:2em auto;padding:0 1em;color:#222}
h1{font-size:1.5em}h2{border-bottom:1px solid #ccc;padding-bottom:.2em;margin-top:1.8em}
table{border-collapse:collapse;margin:.5em 0;font-size:.9em}td,th{border:1px solid #ccc;padding:.25em .6em;text-align:left}
th{background:#f2f2f2}td.num{text-align:right;font-variant-numeric:tabular-nums}
pre{background:#f7f7f7;padding:.8em;overflow:auto;font-size:.8em;max-height:30em}
figure{margin:1em 0}figure img{max-width:100%;border:1px solid #ddd}figcaption{font-size:.85em;color:#555}
.warn{color:#a00;font-weight:bold}.ok{color:#060}
"""


def render(run: RunDirectory) -> str:
    """The HTML page of ``run`` as text.

    Raises
    ------
    RunFileError
        A file the page is made from holds values of another shape than formation writes
        (each section names the file it reads).
    """
    sections = [(_command_section, "command.json" if run.command is not None else "run.json"),
                (_results_section, run.results_file), (_safety_section, "safety.json, result.json"),
                (_figures_section, "*.png"), (_scenario_section, "scenario.yaml")]
    parts = [f"<!DOCTYPE html><html lang='en'><head><meta charset='utf-8'>"
             f"<title>formation report: {_e(run.path.name)}</title><style>{STYLE}</style></head><body>",
             f"<h1>formation {run.kind} run: {_e(run.path.name)}</h1>"]
    for section, files in sections:
        try:
            parts.append(section(run))
        except (KeyError, IndexError, TypeError, ValueError, AttributeError) as exc:
            if isinstance(exc, RunFileError):
                raise
            raise RunFileError(f"{run.path}: {files}: not what formation writes "
                               f"({type(exc).__name__}: {exc})") from None
    parts.append("</body></html>")
    return "\n".join(parts)


def write_report(path: Path, out: Path | None = None, run: RunDirectory | None = None) -> Path:
    """Write the report of run directory ``path`` to ``out`` (default ``path/report.html``);
    ``run``: ``read_run(path)`` when the caller has it. The target is checked before the page
    is made (:func:`formation.output.destination`: a device or FIFO there is refused)."""
    from formation.output import destination, write_text

    run = read_run(path) if run is None else run
    target = Path(out) if out is not None else run.path / "report.html"
    destination(target)
    write_text(target, render(run))
    return target


def _e(value) -> str:
    return html.escape(str(value), quote=True)


def _cell(value, key: str = "") -> str:
    """A table cell; numbers shown to 6 significant digits, the exact JSON value in ``data-value``."""
    if isinstance(value, bool) or value is None or isinstance(value, str):
        text = "-" if value is None else str(value)
        return f"<td data-key='{_e(key)}'>{_e(text)}</td>"
    if isinstance(value, (int, float)):
        return (f"<td class='num' data-key='{_e(key)}' data-value='{value!r}' title='{value!r}'>"
                f"{value:.6g}</td>")
    if isinstance(value, list) and all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in value):
        shown = ", ".join(f"{v:.6g}" for v in value)
        return f"<td class='num' data-key='{_e(key)}' data-value='{_e(json.dumps(value))}'>[{_e(shown)}]</td>"
    return f"<td data-key='{_e(key)}'><code>{_e(json.dumps(value))}</code></td>"


def _table(rows: list[dict], columns: list[str] | None = None) -> str:
    columns = columns or list(dict.fromkeys(k for r in rows for k in r))
    head = "".join(f"<th>{_e(c)}</th>" for c in columns)
    body = "".join("<tr>" + "".join(_cell(r.get(c), c) for c in columns) + "</tr>" for r in rows)
    return f"<table><tr>{head}</tr>{body}</table>"


def _pairs(mapping: dict) -> str:
    body = "".join(f"<tr><th>{_e(k)}</th>{_cell(v, k)}</tr>" for k, v in mapping.items())
    return f"<table>{body}</table>"


def _command_section(run: RunDirectory) -> str:
    from formation.figures.run_figures import versions

    if run.command is not None:
        line = run.command["command"]
        found = run.command.get("versions", {})
        note = "as recorded in command.json"
    else:
        line = _reconstructed(run)
        found = versions()
        note = "not recorded by this command; the versions of the toolkit that wrote this report"
    rows = "".join(f"<tr><th>{_e(k)}</th><td>{_e(v)}</td></tr>" for k, v in found.items())
    return (f"<h2>Command</h2><pre id='command'>{_e(line)}</pre>"
            f"<h2>Versions</h2><p>{_e(note)}</p><table id='versions'>{rows}</table>"
            f"<p>Directory: <code>{_e(run.path.resolve())}</code></p>")


def _reconstructed(run: RunDirectory) -> str:
    """The command that reproduces a run whose command was not recorded."""
    if run.kind == "simulate":
        return f"formation simulate {run.path / 'scenario.yaml'}   # reproduces this run"
    if run.kind == "optimize":
        identity = read_json(run.path / "run.json")
        options = " ".join(f"--option {k}={v}" for k, v in (identity.get("options") or {}).items())
        return (f"formation optimize {identity.get('scenario')} --method {identity.get('method')} "
                f"--budget {identity.get('budget')} --seed {identity.get('seed')} {options} "
                f"--prefilter {identity.get('prefilter', 'none')} --out {run.path}").replace("  ", " ")
    if run.kind == "pareto":
        r = run.results
        return (f"formation pareto {r.get('scenario')} --objectives {','.join(r.get('objectives', []))} "
                f"--out {run.path}   # budget, seed and constraints were not recorded "
                f"({r.get('evaluations')} evaluations)")
    return f"formation {run.kind.split()[0]} ... --out {run.path}   # options not recorded"


def _results_section(run: RunDirectory) -> str:
    r = run.results
    title = f"<h2>Results</h2><p>From <code>{_e(run.results_file)}</code>.</p>"
    if run.kind == "simulate (several designs)":
        return title + _table(r)
    if run.kind == "compare":
        rows = [{k: v for k, v in m.items() if k not in ("best_design", "per_seed")} for m in r["methods"]]
        top = {k: v for k, v in r.items() if k != "methods"}
        return title + _pairs(top) + _table(rows) + "<h3>Best designs and per-seed values</h3>" + _table(
            [{"method": m["method"], "per_seed": m.get("per_seed"), "best_design": m.get("best_design")}
             for m in r["methods"]])
    if run.kind == "reproduce":
        return (title + "<h3>The paper's designs</h3>" + _table(r["references"])
                + "<h3>Our optimisations</h3>" + _table(r["optimisations"]))
    if run.kind == "pareto":
        rows = [{"point": i, **p["objectives"], "design": p["design"]} for i, p in enumerate(r["front"])]
        top = {k: v for k, v in r.items() if k not in ("front", "hypervolume_history")}
        return title + _pairs(top) + f"<h3>Front ({len(rows)} designs)</h3>" + _table(rows)
    if run.kind == "optimize":
        top = {k: v for k, v in r.items() if k not in ("variables", "returned")}
        return title + _pairs(top) + "<h3>Design variables</h3>" + _table(r.get("variables", []))
    return title + _pairs(r)


def _safety_section(run: RunDirectory) -> str:
    sections = safety_sections(run)
    if not sections:
        return "<h2>Safety</h2><p>No trajectory was recorded in this run directory.</p>"
    parts = ["<h2>Safety</h2>"]
    for title, summary, provenance in sections:
        parts.append(f"<h3>{_e(title)}</h3><p><small>{_e(provenance)}</small></p>")
        parts.append(_safety_table(summary))
        parts.append(_filter_intervals(summary.get("filter")))
    return "".join(parts)


def _safety_table(s: dict) -> str:
    rows = []
    pair = s.get("min_agent_distance")
    if pair:
        rows.append(("closest agent pair", _cell(pair["value"], "min_agent_distance"),
                     f"agents {pair['agents'][0]} and {pair['agents'][1]} at t = {pair['time']:.1f} s",
                     _verdict(pair["value"], pair.get("limit"), "floor")))
    obstacle = s.get("min_obstacle_distance")
    if obstacle:
        rows.append(("closest approach to an obstacle surface", _cell(obstacle["value"], "min_obstacle_distance"),
                     f"agent {obstacle['agent']} at t = {obstacle['time']:.1f} s",
                     _verdict(obstacle["value"], obstacle.get("limit"), "floor")))
    saturated = s.get("saturated_steps")
    if saturated:
        rows.append(("saturated acceleration commands", _cell(saturated["value"], "saturated_steps"),
                     f"of {saturated['agent_steps']} agent-steps ({100 * saturated['share']:.1f} %)",
                     f"limit {saturated.get('max_acceleration')} m/s^2"))
    speed = s.get("peak_speed")
    if speed:
        rows.append(("peak speed", _cell(speed["value"], "peak_speed"),
                     f"agent {speed['agent']} at t = {speed['time']:.1f} s",
                     _verdict(speed["value"], speed.get("limit"), "ceiling")))
    rows += _filter_rows(s.get("filter"))
    body = "".join(f"<tr><th>{_e(a)}</th>{b}<td>{_e(c)}</td><td>{d}</td></tr>" for a, b, c, d in rows)
    return ("<table class='safety'><tr><th>quantity</th><th>value (m, m/s, count)</th><th>who and when</th>"
            f"<th>against the limit</th></tr>{body}</table>")


def _filter_rows(f: dict | None) -> list[tuple]:
    """The safety table's rows of what the filter did (none without a filter)."""
    from formation.figures.filter_activity import describe

    if not f:
        return []
    if not f.get("recorded", True):
        return [("safety filter", "<td data-key='filter_active_steps'>-</td>",
                 "not recorded: this run's trajectory was written without the filter's record",
                 "simulate again to see when it acted")]
    rows = [("safety filter active", _cell(f["active_steps"], "filter_active_steps"), describe(f),
             "<span class='ok'>never needed</span>" if f["never"]
             else _e(f"first at t = {f['first']:.1f} s, last at t = {f['last']:.1f} s"))]
    if not f["never"]:
        peak = f["peak_change"]
        mean = f.get("mean_change")
        rows.append(("largest change the filter made", _cell(peak["value"], "filter_peak_change"),
                     f"agent {peak['agent']} at t = {peak['time']:.1f} s",
                     _e(f"m/s^2; mean {mean:.3g} over the changed agent-steps"
                        if mean is not None else "m/s^2")))
        agents = ", ".join(f"{i + 1}: {n}" for i, n in enumerate(f["agent_steps"]))
        rows.append(("agent-steps changed", _cell(sum(f["agent_steps"]), "filter_agent_steps"),
                     f"per agent {agents}", ""))
    if f.get("infeasible_steps"):
        worst = f["peak_infeasibility"]
        rows.append(("steps with a barrier it could not keep", _cell(f["infeasible_steps"],
                                                                    "filter_infeasible_steps"),
                     f"largest violation {worst['value']:.3g} m/s^2, agent {worst['agent']} at "
                     f"t = {worst['time']:.1f} s", "<span class='warn'>infeasible</span>"))
    low = f.get("min_barrier")
    if low:
        rows.append(("lowest barrier (m, below 0: inside a margin)", _cell(low["value"], "min_barrier"),
                     f"at t = {low['time']:.1f} s", _verdict(low["value"], 0.0, "floor")))
    return rows


def _filter_intervals(f: dict | None) -> str:
    """Every interval in which the filter acted, as a table (folded)."""
    if not f or not f.get("intervals"):
        return ""
    body = "".join(f"<tr><td class='num'>{a:.1f}</td><td class='num'>{b:.1f}</td>"
                   f"<td class='num'>{n}</td></tr>" for a, b, n in f["intervals"])
    return (f"<details class='filter-intervals'><summary>When the safety filter acted "
            f"({len(f['intervals'])} intervals of consecutive steps)</summary><table><tr><th>from t [s]</th>"
            f"<th>to t [s] (last step)</th><th>steps</th></tr>{body}</table></details>")


def _verdict(value, limit, sense: str) -> str:
    if limit is None:
        return "no limit in this scenario"
    bad = value < limit if sense == "floor" else value > limit + 1e-9
    word = "below the floor" if sense == "floor" else "above the limit"
    cls, text = ("warn", f"{word} {limit:g}") if bad else ("ok", f"within the {sense} {limit:g}")
    return f"<span class='{cls}'>{_e(text)}</span>"


def _figures_section(run: RunDirectory) -> str:
    if not run.figures:
        return "<h2>Figures</h2><p>This run directory holds no figures.</p>"
    parts = [f"<h2>Figures ({len(run.figures)})</h2>"]
    for figure in run.figures:
        name = figure.relative_to(run.path).as_posix()
        data = base64.b64encode(read_bytes(figure)).decode("ascii")
        parts.append(f"<figure><img src='data:image/png;base64,{data}' alt='{_e(name)}' "
                     f"data-file='{_e(name)}'><figcaption>{_e(name)}</figcaption></figure>")
    return "".join(parts)


def _scenario_section(run: RunDirectory) -> str:
    if run.scenario_file is None:
        return "<h2>Scenario</h2><p>No resolved scenario in this directory.</p>"
    name = run.scenario_file.relative_to(run.path)
    text = read_text(run.scenario_file)
    return f"<h2>Scenario</h2><p>The resolved scenario, <code>{_e(name)}</code>:</p><pre>{_e(text)}</pre>"
