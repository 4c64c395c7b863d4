"""``formation report``: one self-contained page that embeds every figure and quotes the run's JSON."""

from __future__ import annotations

import base64
import json
from html.parser import HTMLParser
from pathlib import Path

import matplotlib.image
import pytest

from cli_runner import run

FMINCON = "24.0777,0.0021,66.2946,16.8299,22.0434,50.8013"
GA = "91.9202,1.5019,82.4238,14.4036,34.2422,409.643"


class Page(HTMLParser):
    """Every ``<img>`` and every cell carrying a ``data-value``, in order."""

    def __init__(self):
        super().__init__()
        self.images: list[dict] = []
        self.values: list[tuple[str, str]] = []
        self.tags: set[str] = set()

    def handle_starttag(self, tag, attrs):
        attrs = dict(attrs)
        self.tags.add(tag)
        if tag == "img":
            self.images.append(attrs)
        if "data-value" in attrs:
            self.values.append((attrs.get("data-key", ""), attrs["data-value"]))


def report_of(directory: Path) -> tuple[Page, str]:
    code, _, err = run("report", str(directory))
    assert code == 0, err
    text = (directory / "report.html").read_text(encoding="utf-8")
    page = Page()
    page.feed(text)
    return page, text


@pytest.fixture(scope="module")
def simulated(tmp_path_factory) -> Path:
    directory = tmp_path_factory.mktemp("report") / "fig4"
    code, _, err = run("simulate", "paper", "--design", FMINCON, "--design", GA, "--set", "time.horizon=40",
                       "--out", str(directory))
    assert code == 0, err
    return directory


def assert_embeds_every_figure(directory: Path, page: Page) -> None:
    figures = sorted(p.relative_to(directory).as_posix() for p in directory.rglob("*.png"))
    assert sorted(img["data-file"] for img in page.images) == figures and figures
    for img in page.images:
        prefix = "data:image/png;base64,"
        assert img["src"].startswith(prefix)                    # self-contained: no file reference
        assert base64.b64decode(img["src"][len(prefix):]) == (directory / img["data-file"]).read_bytes()


def test_report_of_several_designs_embeds_every_figure_and_quotes_the_json(simulated):
    page, text = report_of(simulated)
    assert_embeds_every_figure(simulated, page)
    assert len(page.images) == 5
    rows = json.loads((simulated / "simulate.json").read_text())
    quoted = [(k, v) for k, v in page.values if k in ("settling_time", "min_agent_distance", "peak_speed")]
    results = [(k, repr(row[k])) for row in rows for k in ("settling_time", "min_agent_distance", "peak_speed")]
    assert sorted(results) == sorted(quoted[:len(results)])
    # the safety summary quotes each run's result.json too, and names when
    for row, name in zip(rows, ("1-fmincon-table-1", "2-ga-table-2")):
        single = json.loads((simulated / name / "result.json").read_text())
        assert single["min_obstacle_distance"] == row["min_obstacle_distance"]
        assert ("min_obstacle_distance", repr(single["min_obstacle_distance"])) in page.values
    assert "closest agent pair" in text and "agents 1 and 3 at t = " in text
    assert "formation simulate paper --design" in text                          # the command, recorded
    assert "numpy" in text and "formation-toolkit" in text                        # versions
    assert "name: paper" in text                                                  # resolved scenario
    assert "script" not in page.tags


def test_report_of_an_optimisation_quotes_result_json(tmp_path):
    out = tmp_path / "opt"
    code, printed, err = run("optimize", "paper", "--method", "random-search", "--budget", "2",
                             "--set", "time.horizon=40", "--out", str(out), "--json")
    assert code == 0, err
    for name in ("convergence.png", "paths.png", "error.png"):           # optimize --out writes figures
        assert (out / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
        assert matplotlib.image.imread(out / name).shape[0] > 100
    command = json.loads((out / "command.json").read_text())
    assert command["command"].startswith("formation optimize paper --method random-search --budget 2")
    page, text = report_of(out)
    assert_embeds_every_figure(out, page)
    assert command["command"] in text
    summary = json.loads((out / "result.json").read_text())
    assert ("best_objective", repr(summary["best_objective"])) in page.values
    assert ("evaluations", repr(summary["evaluations"])) in page.values
    safety = json.loads((out / "safety.json").read_text())
    assert safety["design"] == summary["best_design"]
    assert ("peak_speed", repr(safety["peak_speed"]["value"])) in page.values
    assert "no limit in this scenario" in text                                     # paper.yaml: no speed limit


def test_report_of_a_directory_that_is_no_run_is_a_one_line_error(tmp_path):
    code, _, err = run("report", str(tmp_path))
    assert code == 2 and err.count("\n") == 1 and err.startswith("formation: error: RUN_DIR:")
