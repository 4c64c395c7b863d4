"""Figures: paths, error overlay, convergence, potential field, animation, run-directory hooks.

Every figure is rendered to a file and decoded again; the checks read what a
reviewer would look for (markers named with the run's own instants, failures
kept off the value axis, the clock start explained).
"""

from __future__ import annotations

import json
from pathlib import Path

import matplotlib.image
import numpy as np
import pytest
from PIL import Image

import formation
from formation.figures.canvas import timeline
from formation.figures.convergence import convergence_figure
from formation.figures.error import error_figure
from formation.figures.field import obstacle_potential
from formation.figures.paths import plot_paths
from formation.output import save_figure
from cli_runner import run

DATA = Path(__file__).parent / "data"
FMINCON = [24.0777, 0.0021, 66.2946, 16.8299, 22.0434, 50.8013]
GA = [91.9202, 1.5019, 82.4238, 14.4036, 34.2422, 409.6430]
SHORT = {"time.horizon": 40.0}
PNG = b"\x89PNG\r\n\x1a\n"


def assert_png(path: Path) -> np.ndarray:
    """A valid PNG that decodes to a non-empty RGB(A) image; returns the pixels."""
    assert path.read_bytes()[:8] == PNG
    pixels = matplotlib.image.imread(path)
    assert pixels.ndim == 3 and pixels.shape[0] > 100 and pixels.shape[1] > 100
    return pixels


@pytest.fixture(scope="module")
def short():
    """The paper on a 40 s horizon with Table 1 and Table 2 recorded (both settle before 40 s)."""
    scenario = formation.load_scenario("paper", overrides=SHORT)
    return scenario, formation.simulate(scenario, [FMINCON, GA], record=True)


def legend_texts(ax) -> list[str]:
    return [t.get_text() for t in ax.get_legend().get_texts()]


def test_timeline_puts_the_settled_instant_at_clock_start_plus_settling_time(short):
    scenario, result = short
    line = timeline(result.traces[0], scenario, result.settling_time[0])
    assert line.clock_reason == "gain switch"
    assert line.clock_start == pytest.approx(2.8)
    assert line.settled == pytest.approx(2.8 + result.settling_time[0])
    assert line.settled == pytest.approx(result.traces[0].time[-1])   # the paper's rule stops the run there
    assert line.passage == pytest.approx(10.1)


def test_paths_mark_switch_settling_snapshots_and_zoom(short, tmp_path):
    scenario, result = short
    figure = plot_paths(result.traces[0], scenario, result.settling_time[0])
    whole, zoom = figure.axes
    assert legend_texts(whole) == ["obstacle", "virtual leader", "agent 1", "agent 2", "agent 3", "agent 4"]
    markers = legend_texts(zoom)
    assert "gain switch at 2.8 s" in markers and "settled at 36.8 s" in markers
    assert "formation snapshot" in markers
    assert any(m.startswith("closest to obstacle: agent ") for m in markers)
    # agents differ in marker as well as colour
    agent_lines = [l for l in whole.get_lines() if l.get_label().startswith("agent")]
    assert len({l.get_marker() for l in agent_lines}) == 4 and len({l.get_color() for l in agent_lines}) == 4
    # the zoom is tighter than the whole run and holds the obstacle
    (x0, x1), (y0, y1) = zoom.get_xlim(), zoom.get_ylim()
    assert x1 - x0 < whole.get_xlim()[1] - whole.get_xlim()[0]
    assert x0 < -20 and x1 > 20 and y0 < -20 and y1 > 20
    assert_png(save_figure(figure, tmp_path / "paths.png"))


def test_paths_of_a_3d_run_have_a_3d_view(tmp_path):
    scenario = formation.load_scenario(DATA / "tiny_3d.yaml")
    trace = formation.simulate(scenario, record=True).traces[0]
    figure = plot_paths(trace, scenario)
    assert figure.axes[0].name == "3d" and figure.axes[0].get_zlabel() == "z [m]"
    assert figure.axes[1].get_title().startswith("avoidance phase (x-y view)")
    assert_png(save_figure(figure, tmp_path / "paths3d.png"))


def test_error_overlay_names_each_settling_time_and_its_clock(short, tmp_path):
    scenario, result = short
    figure = error_figure(scenario, result.traces, ["fmincon", "ga"], list(result.settling_time))
    ax = figure.axes[0]
    texts = legend_texts(ax)
    assert texts[0] == "fmincon: settling_time 34.0 s (from 2.8 s to 36.8 s)"
    assert texts[1] == "ga: settling_time 34.7 s (from 0.0 s to 34.7 s)"
    assert "clock start (gain switch), in the run's colour" in texts
    assert "gain switch" in ax.get_legend().get_title().get_text()
    dots = [l for l in ax.get_lines() if l.get_marker() == "o" and len(l.get_xdata()) == 1]
    assert sorted(float(d.get_xdata()[0]) for d in dots) == pytest.approx([34.7, 36.8])
    assert ax.get_yscale() == "log"
    assert_png(save_figure(figure, tmp_path / "error.png"))


def test_convergence_keeps_failures_off_the_value_axis(tmp_path):
    scenario = formation.load_scenario("paper")
    failing = np.minimum.accumulate(np.r_[np.full(20, 1e10), np.full(10, 2999.0), np.linspace(200, 33, 100)])
    other = np.minimum.accumulate(np.r_[np.full(3, 1e10), np.linspace(150, 31.5, 127)])
    figure = convergence_figure({"ga": [failing, other], "de": [other]}, scenario)
    ax = figure.axes[0]
    assert ax.get_yscale() == "log" and ax.get_ylabel() == "best settling_time so far [s]"
    assert ax.get_ylim()[1] < 1000                                   # neither 1e10 nor 2999 s on the axis
    texts = legend_texts(ax)
    assert "band: best to worst seed" in texts
    assert any(t.startswith("no success yet") for t in texts)
    assert "published fmincon (Table 1): 34 s" in texts and "published ga (Table 2): 34.7 s" in texts
    assert_png(save_figure(figure, tmp_path / "convergence.png"))


@pytest.mark.parametrize("power", [1.0, 2.0, 4.0])
def test_obstacle_potential_is_the_integral_of_the_push(power):
    d = np.array([21.0, 30.0, 45.0])
    h = 1e-5
    slope = (obstacle_potential(d + h, 2.0, 30.0, power) - obstacle_potential(d - h, 2.0, 30.0, power)) / (2 * h)
    np.testing.assert_allclose(-slope, 2.0 * (30.0 / d) ** power, rtol=1e-6)


def test_plot_field_any_exponent(tmp_path):
    out = tmp_path / "field.png"
    code, printed, err = run("plot", "field", "paper", "--design", ",".join(map(str, FMINCON)),
                             "--set", "controller.terms.obstacle.power=2", "--set", "time.horizon=40",
                             "--time", "8", "--agent", "3", "--out", str(out), "--json")
    assert code == 0, err
    assert json.loads(printed)["agent"] == 3
    assert_png(out)
    code, _, err = run("plot", "field", "paper", "--agent", "9", "--set", "time.horizon=5",
                       "--out", str(tmp_path / "x.png"))
    assert code == 2 and err.count("\n") == 1 and "--agent" in err


def test_animate_writes_a_bounded_gif_of_two_designs(tmp_path):
    out = tmp_path / "swarm.gif"
    code, printed, err = run("animate", "paper", "--design", ",".join(map(str, FMINCON)),
                             "--design", ",".join(map(str, GA)), "--set", "time.horizon=40",
                             "--frames", "6", "--out", str(out), "--json")
    assert code == 0, err
    report = json.loads(printed)
    assert report["labels"] == ["fmincon (Table 1)", "ga (Table 2)"] and report["frames"] == 6
    with Image.open(out) as gif:
        assert gif.format == "GIF" and gif.n_frames == 6 and gif.size[0] > 400


def test_animate_mp4_without_ffmpeg_is_a_one_line_error(tmp_path, monkeypatch):
    monkeypatch.setattr("shutil.which", lambda name, *a, **k: None)
    code, _, err = run("animate", "paper", "--out", str(tmp_path / "swarm.mp4"))
    assert code == 2 and err.count("\n") == 1
    assert "ffmpeg" in err and "apt-get install ffmpeg" in err
    assert not (tmp_path / "swarm.mp4").exists()


def test_simulate_with_several_designs_keeps_the_single_design_json():
    code, single, _ = run("simulate", "paper", "--design", ",".join(map(str, FMINCON)), "--set",
                          "time.horizon=40", "--json")
    code_many, many, err = run("simulate", "paper", "--design", ",".join(map(str, FMINCON)), "--design",
                               ",".join(map(str, GA)), "--set", "time.horizon=40", "--json")
    assert code == code_many == 0, err
    rows = json.loads(many)
    assert [r["label"] for r in rows] == ["fmincon (Table 1)", "ga (Table 2)"]
    assert {k: v for k, v in rows[0].items() if k != "label"} == json.loads(single)
    assert rows[1]["settling_time"] == pytest.approx(34.7)
