"""``formation report`` says when the safety filter acted: intervals, counts, peaks, a figure."""

from __future__ import annotations

import json
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest
from cli_runner import run

import formation
from formation.figures.filter_activity import SHOWN_INTERVALS, describe, filter_activity

FMINCON = "24.0777,0.0021,66.2946,16.8299,22.0434,50.8013"
#: paper-safe with a filter that, for the fmincon design, never has to act
RELAXED = ("controller.filter.agent_margin=0.5", "controller.filter.obstacle_margin=0.1",
           "controller.filter.braking=1", "controller.filter.gamma=1")
HORIZON = "time.horizon=30"


def simulated(directory: Path, *overrides: str) -> Path:
    sets = [word for o in (HORIZON, *overrides) for word in ("--set", o)]
    code, _, err = run("simulate", "paper-safe", "--design", FMINCON, *sets, "--out", str(directory))
    assert code == 0, err
    return directory


def report(directory: Path) -> tuple[str, str, dict]:
    """(printed line, page, --json document) of ``formation report``."""
    code, printed, err = run("report", str(directory))
    assert code == 0, err
    code, document, err = run("report", str(directory), "--json")
    assert code == 0, err
    return printed, (directory / "report.html").read_text(encoding="utf-8"), json.loads(document)


@pytest.fixture(scope="module")
def acting(tmp_path_factory) -> Path:
    return simulated(tmp_path_factory.mktemp("filter") / "acting")


@pytest.fixture(scope="module")
def idle(tmp_path_factory) -> Path:
    return simulated(tmp_path_factory.mktemp("filter") / "idle", *RELAXED)


def test_the_report_says_when_the_filter_acted(acting):
    row = json.loads((acting / "result.json").read_text())
    printed, page, document = report(acting)
    activity = document["filter"]["this design"]
    # the engine's own record of the same run, independently: the steps on which some agent's
    # command changed, and their runs of consecutive steps
    scenario = formation.load_scenario("paper-safe", [HORIZON])
    trace = formation.simulate(scenario, [float(x) for x in FMINCON.split(",")],
                               record=True).traces[0]
    steps = np.flatnonzero(trace.filter_active.any(axis=1))
    assert len(steps) == row["filter_active_steps"] == activity["active_steps"] > 0
    starts = [int(s) for k, s in enumerate(steps) if k == 0 or steps[k - 1] != s - 1]
    ends = [int(s) for k, s in enumerate(steps) if k == len(steps) - 1 or steps[k + 1] != s + 1]
    assert activity["intervals"] == [[float(trace.time[a]), float(trace.time[b]), b - a + 1]
                                     for a, b in zip(starts, ends)]
    assert len(activity["intervals"]) >= 2          # the start (pairs) and the obstacle's passage
    assert activity["first"] == float(trace.time[steps[0]])
    assert activity["last"] == float(trace.time[steps[-1]])
    assert activity["never"] is False and activity["infeasible_steps"] == 0
    assert activity["peak_change"]["value"] == row["filter_peak_change"]
    assert activity["min_barrier"]["value"] == row["min_barrier"]
    assert sum(activity["agent_steps"]) == int(trace.filter_active.sum())
    # the printed line, the page and the figure say the same
    line = describe(activity)
    assert line.startswith(f"active on {int(row['filter_active_steps'])} of {row['steps']} steps, in "
                           f"{len(activity['intervals'])} intervals: t = ")
    a, b, _ = activity["intervals"][0]
    assert f"{a:.1f}-{b:.1f} s" in line
    assert f"safety filter, this design: {line}" in printed
    assert "safety filter active" in page and line in page
    assert f"data-key='filter_active_steps' data-value='{int(row['filter_active_steps'])}'" in page
    assert f"data-key='filter_peak_change' data-value='{row['filter_peak_change']!r}'" in page
    assert f"first at t = {a:.1f} s" in page
    assert "When the safety filter acted" in page                      # every interval, folded
    assert "filter.png" in document["figures"] and "data-file='filter.png'" in page
    with np.load(acting / "trajectory.npz") as data:                  # the record is kept
        assert np.array_equal(data["filter_active"], trace.filter_active)
        assert np.array_equal(data["barrier"], trace.barrier, equal_nan=True)


def test_the_report_says_when_the_filter_never_acted(idle):
    row = json.loads((idle / "result.json").read_text())
    assert row["filter_active_steps"] == 0
    printed, page, document = report(idle)
    activity = document["filter"]["this design"]
    assert activity["never"] is True and activity["intervals"] == [] and activity["first"] is None
    assert activity["active_steps"] == 0 and activity["peak_change"] is None
    assert "safety filter, this design: the filter never acted (over " in printed
    assert "the filter never acted" in page and "never needed" in page
    assert "data-key='filter_active_steps' data-value='0'" in page
    assert "When the safety filter acted" not in page
    assert (idle / "filter.png").exists()


def test_a_run_without_a_filter_reports_none(tmp_path):
    out = tmp_path / "paper"
    code, _, err = run("simulate", "paper", "--design", FMINCON, "--set", HORIZON, "--out", str(out))
    assert code == 0, err
    printed, page, document = report(out)
    assert document["filter"] == {} and "safety filter" not in printed
    assert "safety filter" not in page and not (out / "filter.png").exists()


def test_an_old_trajectory_without_the_record_says_so(acting, tmp_path):
    out = tmp_path / "old"
    out.mkdir()
    for item in acting.iterdir():
        if item.name not in ("trajectory.npz", "report.html"):
            (out / item.name).write_bytes(item.read_bytes())
    with np.load(acting / "trajectory.npz") as data:
        np.savez(out / "trajectory.npz", **{k: data[k] for k in data.files
                                            if not k.startswith(("filter_", "barrier"))})
    printed, page, _ = report(out)
    assert "safety filter, this design: not recorded in this run's trajectory" in printed
    assert "not recorded" in page


def test_intervals_of_a_synthetic_record():
    active = np.zeros((12, 2), dtype=bool)
    active[[1, 2, 3], 0] = True
    active[3, 1] = True
    active[7, 1] = True                     # a single step
    active[[9, 10, 11], 1] = True           # to the end of the run
    change = np.where(active, 0.5, 0.0)
    change[10, 1] = 1.25
    trace = SimpleNamespace(time=np.arange(12) * 0.5, filter_active=active, filter_change=change,
                            filter_infeasibility=np.zeros((12, 2)),
                            barrier=np.concatenate([[np.nan], np.linspace(3.0, -0.5, 11)]))
    activity = filter_activity(trace)
    assert activity["intervals"] == [[0.5, 1.5, 3], [3.5, 3.5, 1], [4.5, 5.5, 3]]
    assert activity["active_steps"] == 7 and activity["agent_steps"] == [3, 5]
    assert activity["peak_change"] == {"value": 1.25, "time": 5.0, "agent": 2}
    assert activity["min_barrier"] == {"value": -0.5, "time": 5.5}
    assert activity["mean_change"] == pytest.approx((7 * 0.5 + 1.25) / 8)
    assert describe(activity) == ("active on 7 of 12 steps, in 3 intervals: "
                                  "t = 0.5-1.5 s, 3.5 s, 4.5-5.5 s")
    # many intervals: the line names the first few
    many = np.zeros((40, 1), dtype=bool)
    many[::2] = True
    trace = SimpleNamespace(time=np.arange(40) * 0.1, filter_active=many,
                            filter_change=many * 1.0, filter_infeasibility=np.zeros((40, 1)),
                            barrier=np.ones(40))
    line = describe(filter_activity(trace))
    assert line.endswith(f"and {20 - SHOWN_INTERVALS} more")
    assert filter_activity(SimpleNamespace(filter_active=None)) is None
