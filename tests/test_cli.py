"""The ``formation`` command line: output, files written, and one-line errors with exit code 2."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import formation
from formation import output
from formation.figures import plotting
from formation.cli.main import COMMANDS
from formation.registry import Entry, Registry
from cli_runner import run

FMINCON = "24.0777,0.0021,66.2946,16.8299,22.0434,50.8013"
"""The paper's Table 1 design: settles in 34.0 s, closest agents 2.1037 m."""

RUN_FILES = ("result.json", "trajectory.npz", "trajectory.csv", "scenario.yaml", "paths.png",
             "error.png")


def executable() -> list[str]:
    """The installed ``formation`` console script, or the module run by this interpreter."""
    script = shutil.which("formation") or shutil.which("formation", path=str(Path(sys.executable).parent))
    return [script] if script else [sys.executable, "-m", "formation.cli.main"]


def run_installed(*args: str, cwd: Path | None = None) -> subprocess.CompletedProcess:
    done = subprocess.run(executable() + list(args), capture_output=True, text=True, cwd=cwd,
                          timeout=120)
    assert "Traceback" not in done.stderr
    return done


def assert_one_line_error(code: int, err: str, *fragments: str) -> None:
    assert code == 2
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert lines[0].startswith("formation: error: ")
    for fragment in fragments:
        assert fragment in lines[0]


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory) -> tuple[Path, str]:
    """A run directory written by ``simulate paper --design FMINCON --out DIR --json``."""
    directory = tmp_path_factory.mktemp("run") / "new" / "dir"
    code, out, err = run("simulate", "paper", "--design", FMINCON, "--out", str(directory), "--json")
    assert code == 0, err
    return directory, out


# -- the group ------------------------------------------------------------------

def test_help_lists_every_command_without_importing_it(tmp_path):
    probe = ("import sys; from formation.cli.main import main; code = main(['--help']); "
             "heavy = [m for m in ('formation.cli.simulate', 'formation.cli.validate', "
             "'formation.cli.plugins_cmd', 'matplotlib', 'pymoo', 'control') if m in sys.modules]; "
             "sys.exit(f'imported: {heavy}' if heavy else code)")
    # run outside the checkout: its formation/ would shadow the installed package
    done = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, timeout=60,
                          cwd=tmp_path)
    assert done.returncode == 0, done.stderr
    for name, (_, short_help) in COMMANDS.items():
        assert name in done.stdout and short_help in done.stdout


def test_installed_executable_shows_help_and_version():
    assert "simulate" in run_installed("--help").stdout
    done = run_installed("--version")
    assert done.returncode == 0 and formation.__version__ in done.stdout


def test_no_arguments_shows_help():
    code, out, _ = run()
    assert code == 0 and "Commands:" in out


def test_unknown_command_suggests_the_closest():
    code, _, err = run("simulte", "paper")
    assert_one_line_error(code, err, "simulte", "did you mean 'simulate'")


def test_unknown_option_is_one_line():
    code, _, err = run("simulate", "paper", "--bogus")
    assert_one_line_error(code, err, "--bogus")


# -- simulate -----------------------------------------------------------------------

def test_simulate_json_reproduces_table_1_from_any_directory(tmp_path):
    done = run_installed("simulate", "paper", "--design", FMINCON, "--json", cwd=tmp_path)
    assert done.returncode == 0, done.stderr
    row = json.loads(done.stdout)
    assert row["scenario"] == "paper"
    assert round(row["settling_time"], 1) == 34.0
    assert round(row["min_agent_distance"], 4) == 2.1037
    assert row["feasible"] is True and row["failure"] is None and row["settled"] is True
    assert row["design"] == [float(x) for x in FMINCON.split(",")]
    for key in ("min_obstacle_distance", "steps", "duration", "peak_speed"):
        assert key in row


def test_simulate_prints_a_table_with_names_and_units():
    code, out, _ = run("simulate", "paper", "--design", FMINCON)
    assert code == 0
    assert "x1=24.0777" in out and "x6=50.8013" in out
    assert "settling time" in out and "34 s" in out
    assert "feasible, settled" in out
    assert "min agent distance" in out and "2.10372 m" in out
    assert "peak speed" in out and "m/s" in out


def test_simulate_reports_a_failure_as_data():
    code, out, _ = run("simulate", "paper", "--design", "0,0,0,0,0,50", "--json")
    row = json.loads(out)
    assert code == 0 and row["feasible"] is False and row["settling_time"] is None
    assert row["failure"]


def test_out_writes_every_file_and_no_temporary(run_dir):
    directory, _ = run_dir
    assert sorted(p.name for p in directory.iterdir()) == sorted(RUN_FILES)
    for image in ("paths.png", "error.png"):
        assert (directory / image).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_out_result_json_is_the_printed_object(run_dir):
    directory, printed = run_dir
    assert json.loads((directory / "result.json").read_text()) == json.loads(printed)


def test_out_trajectory_npz_holds_the_trace(run_dir):
    directory, printed = run_dir
    steps = json.loads(printed)["steps"]
    with np.load(directory / "trajectory.npz") as data:
        assert set(data.files) == {"time", "positions", "velocities", "acceleration",
                                   "leader_position", "leader_velocity", "mode", "error"}
        assert data["positions"].shape == (steps, 4, 2)
        assert data["leader_position"].shape == (steps, 2)
        assert data["error"].shape == data["mode"].shape == (steps,)


def test_out_trajectory_csv_has_a_header_and_one_row_per_step(run_dir):
    directory, printed = run_dir
    lines = (directory / "trajectory.csv").read_text().splitlines()
    header = lines[0].split(",")
    assert header[:3] == ["t", "leader_x", "leader_y"]
    assert header[3:7] == ["agent1_x", "agent1_y", "agent1_vx", "agent1_vy"]
    assert header[-2:] == ["error", "mode"] and len(header) == 3 + 4 * 4 + 2
    assert len(lines) == 1 + json.loads(printed)["steps"]
    table = np.loadtxt(directory / "trajectory.csv", delimiter=",", skiprows=1)
    with np.load(directory / "trajectory.npz") as data:
        np.testing.assert_allclose(table[:, 0], data["time"], rtol=1e-9)
        np.testing.assert_allclose(table[:, 3:5], data["positions"][:, 0, :], rtol=1e-9)


def test_out_scenario_yaml_resimulates_to_the_same_settling_time(run_dir):
    directory, printed = run_dir
    code, out, err = run("simulate", str(directory / "scenario.yaml"), "--json")
    assert code == 0, err
    assert json.loads(out)["settling_time"] == pytest.approx(json.loads(printed)["settling_time"],
                                                             abs=1e-9)


def test_set_overrides_a_field():
    code, out, _ = run("simulate", "paper", "--design", FMINCON, "--set", "time.horizon=5",
                       "--json")
    row = json.loads(out)
    assert code == 0 and row["settled"] is False and row["duration"] == pytest.approx(5.0)


def test_invalid_set_is_one_line_naming_the_field():
    code, _, err = run("simulate", "paper", "--set", "time.dt=-1")
    assert_one_line_error(code, err, "time.dt")
    done = run_installed("simulate", "paper", "--set", "time.dt=-1")
    assert_one_line_error(done.returncode, done.stderr, "time.dt")


def test_unknown_scenario_is_one_line():
    code, _, err = run("simulate", "no-such-scenario")
    assert_one_line_error(code, err, "no-such-scenario", "bundled: ", "paper, paper-lag, paper-safe, paper-sensible")


@pytest.mark.parametrize("design, fragment", [("1,x,3", "--design"), ("", "--design"),
                                              ("1,2,3", "expected 6 values"),
                                              ("-1,1,1,1,1,30", "x1")])
def test_bad_design_is_one_line(design, fragment):
    code, _, err = run("simulate", "paper", f"--design={design}")
    assert_one_line_error(code, err, fragment)


def test_unwritable_out_is_one_line(run_dir):
    directory, _ = run_dir
    code, _, err = run("simulate", "paper", "--design", FMINCON,
                       "--out", str(directory / "result.json" / "below"))
    assert_one_line_error(code, err, "result.json")


# -- validate ---------------------------------------------------------------------

def test_validate_summarises_a_valid_scenario():
    code, out, _ = run("validate", "paper")
    assert code == 0
    assert out.strip() == ("paper (bundled): ok — 4 agents, 2-D, 6 design variables, 5 terms, "
                           "schedule latched-distance-switch")


def test_validate_reports_file_line_and_path(tmp_path):
    text = formation.scenario.loading.resolve("paper")[1].replace("horizon: 3000.0", "horizon: -3")
    broken = tmp_path / "broken.yaml"
    broken.write_text(text)
    line = next(i for i, row in enumerate(text.splitlines(), 1) if "horizon: -3" in row)
    code, out, err = run("validate", str(broken))
    assert out == ""
    assert_one_line_error(code, err, f"broken.yaml:{line}: time.horizon:")


def test_validate_applies_overrides():
    code, _, err = run("validate", "paper", "--set", "agents.count=0")
    assert_one_line_error(code, err, "agents.count")


# -- plugins ------------------------------------------------------------------------

def test_plugins_lists_every_group_with_distribution_and_summary():
    code, out, _ = run("plugins")
    assert code == 0
    line = next(row for row in out.splitlines() if "paper-settling" in row)
    assert "formation-toolkit" in line and "settling time" in line
    assert "metrics:" in out and "optimisers:" in out


def test_plugins_lists_broken_plugins_and_conflicts(monkeypatch):
    class FailingEntryPoint:
        def load(self):
            raise ImportError("No module named 'missing_dependency'")

    entries = [Entry("terms", "shaky", "shaky:Term", "shaky-dist", FailingEntryPoint()),
               Entry("terms", "twice", "one:Term", "dist-one"),
               Entry("terms", "twice", "two:Term", "dist-two")]
    monkeypatch.setattr("formation.registry._REGISTRY", Registry(entries))
    code, out, _ = run("plugins")
    assert code == 0
    assert "BROKEN: ImportError: No module named 'missing_dependency'" in out
    assert "conflicts:" in out and "dist-one" in out and "dist-two" in out


def test_plugin_details_show_its_parameters():
    code, out, _ = run("plugins", "obstacle-power-repulsion")
    assert code == 0
    reach = next(row for row in out.splitlines() if row.split()[:1] == ["reach"])
    assert reach.split()[:4] == ["reach", "m", "30.0", "tunable"]
    assert "center | surface" in out


def test_unknown_plugin_suggests_the_closest():
    code, _, err = run("plugins", "papr-settling")
    assert_one_line_error(code, err, "did you mean 'paper-settling'")


# -- output and plotting --------------------------------------------------------------

def test_failed_atomic_write_leaves_nothing_behind(tmp_path):
    target = tmp_path / "kept.txt"
    output.write_text(target, "old")
    with pytest.raises(RuntimeError):
        with output.atomic_file(target) as stream:
            stream.write("half")
            raise RuntimeError("interrupted")
    assert target.read_text() == "old" and os.listdir(tmp_path) == ["kept.txt"]


def test_json_is_strict():
    assert json.loads(output.to_json({"a": [float("nan"), float("inf"), 1.5]})) == {"a": [None, None, 1.5]}


@pytest.fixture(scope="module")
def recorded():
    scenario = formation.load_scenario("paper")
    design = [float(x) for x in FMINCON.split(",")]
    return scenario, formation.simulate(scenario, design, record=True).traces[0]


def test_plot_paths_draws_leader_agents_and_obstacle(recorded):
    scenario, trace = recorded
    ax = plotting.plot_paths(trace, scenario).axes[0]
    labels = ax.get_legend_handles_labels()[1]
    assert labels == ["obstacle", "virtual leader", "agent 1", "agent 2", "agent 3", "agent 4"]
    assert ax.get_xlabel() == "x [m]" and ax.get_aspect() == 1.0


def test_plot_error_uses_a_log_axis_and_the_tolerance(recorded, tmp_path):
    _, trace = recorded
    figure = plotting.plot_error([trace, trace], ["a", "b"], 0.05)
    ax = figure.axes[0]
    assert ax.get_yscale() == "log"
    assert "tolerance 0.05 m/s" in ax.get_legend_handles_labels()[1]
    plotting.save_figure(figure, tmp_path / "error.pdf")
    assert (tmp_path / "error.pdf").read_bytes()[:4] == b"%PDF"
    with pytest.raises(ValueError, match="one label per trace"):
        plotting.plot_error([trace], ["a", "b"], 0.05)
