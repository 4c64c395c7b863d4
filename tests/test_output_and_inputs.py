"""Issue 28: nothing outside the named output is replaced, no input hangs or reads without
bound, a changed samples file is a different run, two entries on one field are refused, and
every command-line number is parsed strictly. Devices and FIFOs are private ones made in
``tmp_path``, never the system's."""

from __future__ import annotations

import os
import re
import stat

import pytest

import formation
from formation.errors import OutputError, ScenarioError
from formation.output import destination, write_json, write_text
from formation.studies.optimisation_run import StudyError, run_study
from formation.studies.optimize import robust_objective
from cli_runner import run as cli

NOISE = "agents.initial.velocity_noise.values"


def _fifo(path):
    os.mkfifo(path)
    return path


def _device(path):
    os.mknod(path, 0o600 | stat.S_IFCHR, os.makedev(1, 3))  # a private copy of /dev/null's numbers
    return path


# -- outputs -------------------------------------------------------------------------------
@pytest.mark.parametrize("make, word", [(_fifo, "a FIFO"), (_device, "a character device")])
def test_a_special_file_at_an_output_path_is_refused_and_kept(tmp_path, make, word):
    target = make(tmp_path / "target")
    mode = os.lstat(target).st_mode
    with pytest.raises(OutputError, match=f"target: is {word}, not a regular file"):
        write_text(target, "x")
    assert os.lstat(target).st_mode == mode
    assert sorted(p.name for p in tmp_path.iterdir()) == ["target"]  # no temporary left


def test_a_symlink_is_followed_to_a_regular_file_and_kept(tmp_path):
    real = tmp_path / "real.json"
    real.write_text("old")
    link = tmp_path / "link.json"
    link.symlink_to(real)
    write_json(link, {"a": 1})
    assert link.is_symlink() and os.readlink(link) == str(real)
    assert real.read_text() == '{\n  "a": 1\n}\n'


def test_a_symlink_to_a_fifo_or_nowhere_is_refused(tmp_path):
    (tmp_path / "to-fifo").symlink_to(_fifo(tmp_path / "fifo"))
    (tmp_path / "dangling").symlink_to(tmp_path / "nowhere")
    with pytest.raises(OutputError, match="which is a FIFO"):
        destination(tmp_path / "to-fifo")
    with pytest.raises(OutputError, match="which does not exist"):
        destination(tmp_path / "dangling")
    assert not (tmp_path / "nowhere").exists()


def test_report_out_onto_a_device_is_one_line_exit_2_and_the_device_stays(tmp_path):
    run = tmp_path / "run"
    code, _, err = cli("simulate", "paper", "--out", str(run))
    assert code == 0, err
    device = _device(tmp_path / "null")
    code, out, err = cli("report", str(run), "--out", str(device))
    assert code == 2
    assert err.strip().splitlines() == [f"formation: error: {device}: is a character device, not a "
                                        "regular file; refusing to replace it (write to a new path)"]
    assert stat.S_ISCHR(os.lstat(device).st_mode) and "written" not in out


# -- inputs --------------------------------------------------------------------------------


@pytest.mark.parametrize("make, word", [(_fifo, "a FIFO"), (_device, "a device")])
def test_a_samples_file_that_is_not_a_regular_file_is_not_read(tmp_path, monkeypatch, make, word):
    make(tmp_path / "samples.yaml")
    monkeypatch.chdir(tmp_path)  # a bundled scenario's samples_file is relative to the working directory
    with pytest.raises(ScenarioError, match=f"samples.yaml: expected a YAML file, got {word}"):
        formation.load_scenario("paper", overrides={"uncertainty": {"samples_file": "samples.yaml"}})


def test_a_null_samples_file_is_one_line(tmp_path):
    with pytest.raises(ScenarioError, match="uncertainty.samples_file: expected the name of a YAML "
                                            "file of draws, got null"):
        formation.load_scenario("paper", overrides={"uncertainty": {"samples_file": None}})


def _samples(velocity: float) -> str:
    return "".join(f"- {{{NOISE}: [{velocity}, 0, 0, {velocity}, 0, 0, 0, {-velocity}]}}\n"
                   for _ in range(2))


def test_a_resume_after_the_samples_file_changed_is_refused_naming_it(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    samples = tmp_path / "samples.yaml"
    samples.write_text(_samples(0.5))
    overrides = {"uncertainty": {"samples_file": "samples.yaml"}, "objective.cap": 60.0}
    scenario = formation.load_scenario("paper", overrides=overrides)
    assert list(scenario.input_files) == [str(samples)]
    run_study(scenario, "random-search", {"batch": 2}, 2, 1, tmp_path / "run",
              spec=robust_objective(scenario, "worst"))
    samples.write_text(_samples(0.7))
    changed = formation.load_scenario("paper", overrides=overrides)
    with pytest.raises(StudyError, match=f"the contents of {samples} changed since the run started"):
        run_study(changed, "random-search", {"batch": 2}, 2, 1, tmp_path / "run",
                  spec=robust_objective(changed, "worst"))


@pytest.mark.parametrize("second", ["leader.velocity[0]", "leader.velocity"])
def test_two_uncertainty_entries_on_one_field_are_refused_naming_both(second):
    vary = [{"path": "leader.velocity", "distribution": "normal", "mean": 0.0, "std": 0.1},
            {"path": second, "distribution": "normal", "mean": 0.0, "std": 0.1}]
    with pytest.raises(ScenarioError, match=rf"uncertainty.vary\[1\].path: one entry per field: "
                                            rf"'{re.escape(second)}' "
                                            rf"overlaps 'leader.velocity' of uncertainty.vary\[0\]"):
        formation.load_scenario("paper", overrides={"uncertainty.vary": vary})


def test_two_keys_of_one_sample_on_one_field_are_refused():
    sample = {"leader.velocity": [5.0, 5.0], "leader.velocity[1]": 4.0}
    with pytest.raises(ScenarioError, match="one entry per field"):
        formation.load_scenario("paper", overrides={"uncertainty": {"samples": [sample]}})


# -- numbers on the command line ----------------------------------------------------------
@pytest.mark.parametrize("args, message", [
    (["optimize", "--budget", str(2**64)], "Invalid value for '--budget': 18446744073709551616 is "
                                           "not in the range 1<=x<=1000000000."),
    (["optimize", "--robust", "worst", "--max-failure-rate", "nan"],
     "Invalid value for '--max-failure-rate': 'nan' is not a finite number in 0.0<=x<=1.0"),
    (["evaluate", "--cvar", "nan"], "Invalid value for '--cvar': 'nan' is not a finite number in "
                                    "0.0<x<=1.0"),
    (["animate", "--trail", "inf"], "Invalid value for '--trail': 'inf' is not a finite number"),
])
def test_a_number_out_of_range_is_one_line_exit_2(args, message):
    code, _, err = cli(*args)
    assert code == 2
    assert len(err.strip().splitlines()) == 1 and message in err


def test_numpy_overflow_warnings_do_not_reach_the_terminal():
    code, _, err = cli("evaluate", "paper", "--set", "uncertainty.vary[0].std=1e308", "--draws", "2")
    assert code == 2
    assert len(err.strip().splitlines()) == 1 and "makes the scenario invalid" in err


# -- report inputs -------------------------------------------------------------------------
@pytest.fixture(scope="module")
def simulated_run(tmp_path_factory):
    run = tmp_path_factory.mktemp("run") / "run"
    code, _, err = cli("simulate", "paper", "--out", str(run))
    assert code == 0, err
    return run


def _copy(run, tmp_path):
    import shutil

    target = tmp_path / "r"
    shutil.copytree(run, target)
    return target


@pytest.mark.parametrize("name, damage, message", [
    ("result.json", "[]", "result.json: expected an object at the top, as formation writes it, got list"),
    ("result.json", "null", "result.json: expected an object at the top, as formation writes it, got null"),
    ("result.json", _fifo, "result.json: not a regular file"),
    ("result.json", _device, "result.json: not a regular file"),
    ("safety.json", "garbage", "safety.json: not valid JSON"),
    ("safety.json", '{"min_agent_distance": 3}', "safety.json, result.json: not what formation writes"),
    ("command.json", "[1]", "command.json: expected an object at the top"),
    ("trajectory.npz", b"PK\x03\x04 torn", "trajectory.npz: not a whole trajectory archive"),
])
def test_a_damaged_run_folder_is_one_line_exit_2_for_report(simulated_run, tmp_path, name, damage,
                                                             message):
    run = _copy(simulated_run, tmp_path)
    target = run / name
    if callable(damage):
        target.unlink()
        damage(target)
    elif isinstance(damage, bytes):
        target.write_bytes(damage)
    else:
        target.write_text(damage)
    code, out, err = cli("report", str(run), "--out", str(tmp_path / "page.html"))
    assert code == 2, err
    assert len(err.strip().splitlines()) == 1 and message in err
    assert not (tmp_path / "page.html").exists()


def test_a_fifo_among_the_figures_is_skipped_not_waited_on(simulated_run, tmp_path):
    run = _copy(simulated_run, tmp_path)
    _fifo(run / "extra.png")
    code, out, err = cli("report", str(run), "--out", str(tmp_path / "page.html"))
    assert code == 0, err
    assert "2 figures" in out



def _json_values():
    from hypothesis import strategies as st

    scalars = st.none() | st.booleans() | st.integers(-10**6, 10**6) | st.floats(allow_nan=False) | st.text(max_size=8)
    return st.recursive(scalars, lambda inner: st.lists(inner, max_size=4)
                        | st.dictionaries(st.sampled_from(["settling_time", "min_agent_distance",
                                                           "value", "agents", "time", "label",
                                                           "command", "versions", "filter", "x"]),
                                          inner, max_size=5), max_leaves=12)


def test_report_on_any_json_in_a_run_folder_is_a_page_or_one_line(simulated_run, tmp_path):
    """Property: whatever JSON stands in result.json, safety.json or command.json, report
    writes a page (exit 0) or says one line (exit 2); never a traceback, never exit 1."""
    import json

    from hypothesis import HealthCheck, given, settings
    from hypothesis import strategies as st

    run = _copy(simulated_run, tmp_path)
    originals = {n: (run / n).read_text() for n in ("result.json",)}

    @settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
    @given(name=st.sampled_from(["result.json", "safety.json", "command.json"]), value=_json_values())
    def check(name, value):
        for n, text in originals.items():
            (run / n).write_text(text)
        (run / "safety.json").unlink(missing_ok=True)
        (run / "command.json").unlink(missing_ok=True)
        (run / name).write_text(json.dumps(value))
        code, _, err = cli("report", str(run), "--out", str(tmp_path / "page.html"))
        assert code in (0, 2), err
        assert code == 0 or len(err.strip().splitlines()) == 1, err

    check()


@pytest.mark.parametrize("entry", ["simulate", "evaluate", "optimize", "compare", "pareto", "analyze"])
def test_every_entry_point_says_what_a_scenario_is_when_given_something_else(entry):
    from formation.errors import FormationTypeError

    with pytest.raises(FormationTypeError, match="scenario: expected a Scenario .*got NoneType"):
        getattr(formation, entry)(None, *((["ga"],) if entry == "compare" else ()))


def test_a_scenario_may_be_given_by_name():
    assert formation.simulate("paper").row(0) == formation.simulate(
        formation.load_scenario("paper")).row(0)
