"""Issue 11: no silent wrong answers on resume, no damaged records, Ctrl-C keeps the best so far.

In harm order: a run directory refuses another resolved scenario or another
command; torn rows are cut off and the resumed run equals the uninterrupted
one; a second process and damaged records are refused in one line; SIGINT
and SIGTERM stop at a batch boundary with result.json and best.yaml; a
plug-in's own bug names the plug-in and its place.
"""

from __future__ import annotations

import csv
import json
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

import formation
from formation.cli.main import main
from formation.errors import PluginFailure
from formation.runs.directory import RunDirectory
from formation.studies.optimisation_run import StudyError, run_study

GA = {"pop_size": 6}


@pytest.fixture(scope="module")
def capped():
    return formation.load_scenario("paper", overrides={"objective.cap": 60.0})


def cli(*args: str, env: dict | None = None) -> tuple[int, str, str]:
    with CliRunner(env=env).isolation() as (stdout, stderr, _):
        code = main(list(args))
        return code, stdout.getvalue().decode(), stderr.getvalue().decode()


def rows(path: Path) -> list[list[str]]:
    with open(path / "evaluations.csv", newline="", encoding="utf-8") as stream:
        return list(csv.reader(stream))


def without_wall_time(table):
    return [row[:-1] for row in table]


# -- 1. resume identity ----------------------------------------------------------
def test_resume_with_another_set_is_refused_naming_the_field(tmp_path, capped):
    run_study(capped, "ga", GA, 6, 1, tmp_path)
    finer = formation.load_scenario("paper", overrides={"objective.cap": 60.0, "time.dt": 0.05})
    with pytest.raises(StudyError, match=r"resolved scenario differs: time\.dt was 0\.1, now 0\.05"):
        run_study(finer, "ga", GA, 6, 1, tmp_path)


def test_resume_after_editing_the_scenario_file_is_refused(tmp_path):
    source = tmp_path / "mine.yaml"
    text = formation.scenario.loading.resolve("paper")[1]
    source.write_text(text + "\n", encoding="utf-8")
    code, _, _ = cli("optimize", str(source), "--method", "ga", "--budget", "6", "--option", "pop_size=6",
                     "--set", "objective.cap=60", "--out", str(tmp_path / "run"))
    assert code == 0
    source.write_text(text.replace("horizon: 3000.0", "horizon: 2000.0"), encoding="utf-8")
    code, _, err = cli("optimize", str(source), "--method", "ga", "--budget", "6", "--option", "pop_size=6",
                       "--set", "objective.cap=60", "--out", str(tmp_path / "run"))
    assert code == 2
    assert err.count("\n") == 1 and "time.horizon was 3000.0, now 2000.0" in err


def test_each_command_writes_into_a_directory_of_its_own_kind(tmp_path, capped):
    run_study(capped, "ga", GA, 6, 1, tmp_path)
    with pytest.raises(StudyError, match="run of 'formation optimize', not of 'formation pareto'"):
        RunDirectory(tmp_path).open("pareto", {"budget": 6}, capped.tree)
    with pytest.raises(StudyError, match="not of 'formation compare'"):
        run_study(capped, "ga", GA, 6, 1, tmp_path, kind="compare")
    assert not (tmp_path / ".lock").exists(), "a refused open leaves no lock behind"


def test_the_same_command_resumes_and_records_the_resolved_scenario(tmp_path, capped):
    first, _ = run_study(capped, "ga", GA, 12, 2, tmp_path)
    again, _ = run_study(capped, "ga", GA, 12, 2, tmp_path)
    assert np.array_equal(first.history, again.history)
    identity = json.loads((tmp_path / "run.json").read_text())
    assert identity["kind"] == "optimize" and identity["version"] == formation.__version__
    assert len(identity["scenario_digest"]) == 64
    assert len(rows(tmp_path)) == 13


# -- 2. records ------------------------------------------------------------------
def test_a_torn_row_is_cut_off_reported_and_the_resumed_run_equals_the_uninterrupted_one(
        tmp_path, capped, capsys):
    full, _ = run_study(capped, "ga", GA, 18, 4, tmp_path / "full")
    part = tmp_path / "part"
    run_study(capped, "ga", GA, 18, 4, part)
    data = (part / "evaluations.csv").read_bytes()
    lines = data.splitlines(keepends=True)
    (part / "evaluations.csv").write_bytes(b"".join(lines[:9]) + lines[9][:25])  # killed mid-write
    resumed, _ = run_study(capped, "ga", GA, 18, 4, part)
    assert "cut off a torn last row (25 bytes)" in capsys.readouterr().err
    assert np.array_equal(resumed.history, full.history)
    assert without_wall_time(rows(part)) == without_wall_time(rows(tmp_path / "full"))


def test_a_damaged_row_inside_the_file_is_refused_with_what_to_do(tmp_path, capped):
    run_study(capped, "ga", GA, 6, 4, tmp_path)
    lines = (tmp_path / "evaluations.csv").read_text().splitlines(keepends=True)
    lines[3] = lines[3][:20] + "\r\n"
    (tmp_path / "evaluations.csv").write_text("".join(lines))
    with pytest.raises(StudyError, match=r"line 4 has \d+ fields, expected \d+; the record is damaged: "
                                         r"move the file away"):
        run_study(capped, "ga", GA, 6, 4, tmp_path)


def test_garbage_bytes_in_the_records_are_one_line_not_a_decode_error(tmp_path, capped):
    run_study(capped, "ga", GA, 6, 4, tmp_path)
    with open(tmp_path / "evaluations.csv", "ab") as stream:
        stream.write(b"\xff\xfe\x00garbage\n")
    with pytest.raises(StudyError, match=r"byte \d+ is not UTF-8 text"):
        run_study(capped, "ga", GA, 6, 4, tmp_path)


def test_records_that_are_a_device_are_not_read(tmp_path, capped):
    run_study(capped, "ga", GA, 6, 4, tmp_path)
    (tmp_path / "evaluations.csv").unlink()
    (tmp_path / "evaluations.csv").symlink_to("/dev/zero")
    with pytest.raises(StudyError, match="not a regular file"):
        run_study(capped, "ga", GA, 6, 4, tmp_path)


def test_a_directory_locked_by_a_live_process_is_refused(tmp_path, capped):
    import socket

    holder = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(30)"])
    try:
        tmp_path.joinpath(".lock").write_text(json.dumps({"pid": holder.pid, "host": socket.gethostname()}))
        with pytest.raises(StudyError, match=f"in use by process {holder.pid} on"):
            run_study(capped, "ga", GA, 6, 4, tmp_path)
    finally:
        holder.kill()
        holder.wait()
    assert tmp_path.joinpath(".lock").exists(), "the refused process leaves the holder's lock alone"


def test_a_stale_lock_is_removed_with_a_note(tmp_path, capped, capsys):
    import socket

    gone = subprocess.Popen([sys.executable, "-c", "pass"])
    gone.wait()
    tmp_path.joinpath(".lock").write_text(json.dumps({"pid": gone.pid, "host": socket.gethostname()}))
    result, _ = run_study(capped, "ga", GA, 6, 4, tmp_path)
    assert result.evaluations == 6
    assert f"removed a stale lock of process {gone.pid}" in capsys.readouterr().err
    assert not tmp_path.joinpath(".lock").exists()


# -- 3. SIGINT / SIGTERM (a real process) ----------------------------------------------
def start(out: Path, budget: int) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-m", "formation.cli.main", "optimize", "paper", "--method", "ga",
                             "--budget", str(budget), "--out", str(out)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            cwd=out.parent)  # not the checkout: its formation/ would shadow the install


def wait_for_records(out: Path, process: subprocess.Popen, timeout: float = 120.0) -> None:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        records = out / "evaluations.csv"
        if records.exists() and records.read_bytes().count(b"\n") > 1:
            return
        assert process.poll() is None, process.communicate()
        time.sleep(0.05)
    raise AssertionError("no records appeared")


@pytest.mark.parametrize("signum, code", [(signal.SIGINT, 130), (signal.SIGTERM, 143)])
def test_a_signal_stops_at_a_batch_keeps_the_best_and_the_same_command_resumes(tmp_path, signum, code):
    out = tmp_path / "stopped"
    process = start(out, 600)
    wait_for_records(out, process)
    process.send_signal(signum)
    _, err = process.communicate(timeout=120)
    assert process.returncode == code, err
    assert err.count("\n") == 1 and "best so far" in err and "the same command resumes" in err
    summary = json.loads((out / "result.json").read_text())
    assert summary["interrupted"] == signal.Signals(signum).name
    table = rows(out)
    header, records = table[0], table[1:]
    assert 0 < len(records) == summary["evaluations"] < 600
    objective, feasible = header.index("objective"), header.index("feasible")
    best = min((r for r in records if r[feasible] == "1"), key=lambda r: float(r[objective]))
    assert float(best[objective]) == summary["best_objective"]
    assert [float(v) for v in best[1:7]] == summary["best_design"]
    assert formation.load_scenario(out / "best.yaml").design.initial.tolist() == summary["best_design"]
    if signum == signal.SIGINT:  # resume, and compare with a run never interrupted
        resumed = start(out, 600)
        resumed.communicate(timeout=300)
        whole = start(tmp_path / "whole", 600)
        whole.communicate(timeout=300)
        assert resumed.returncode == whole.returncode == 0
        assert without_wall_time(rows(out)) == without_wall_time(rows(tmp_path / "whole"))
        finished = json.loads((out / "result.json").read_text())
        assert "interrupted" not in finished
        assert finished["best_objective"] == json.loads((tmp_path / "whole" / "result.json").read_text())[
            "best_objective"]


def test_a_second_process_on_the_same_directory_is_refused(tmp_path):
    out = tmp_path / "shared"
    first = start(out, 600)
    try:
        wait_for_records(out, first)
        code, _, err = cli("optimize", "paper", "--method", "ga", "--budget", "600", "--out", str(out))
        assert code == 2 and f"in use by process {first.pid}" in err
    finally:
        first.send_signal(signal.SIGINT)
        first.communicate(timeout=120)


# -- 6. a plug-in's own bug --------------------------------------------------------------
def broken_term_scenario(behaviour):
    scenario = formation.load_scenario("paper", overrides={"time.horizon": 20.0})
    term_id, term = next(iter(scenario.model.terms.items()))

    class Broken(type(term)):
        name = "swirl-term"

        def acceleration(self, ctx, params):
            return behaviour(ctx, super().acceleration(ctx, params))

    broken = Broken.__new__(Broken)
    broken.__dict__.update(term.__dict__)
    scenario.model.terms[term_id] = broken
    return scenario, term_id


def test_a_plugin_exception_names_the_plugin_its_distribution_and_its_place():
    def boom(ctx, value):
        if ctx.step == 50:
            raise ZeroDivisionError("boom at step 50")
        return value

    scenario, term_id = broken_term_scenario(boom)
    with pytest.raises(PluginFailure) as caught:
        formation.simulate(scenario)
    assert str(caught.value) == (f"controller.terms.{term_id} (swirl-term from an unregistered class): "
                                 f"ZeroDivisionError: boom at step 50")
    assert isinstance(caught.value.__cause__, ZeroDivisionError), "--debug shows the plug-in's traceback"


def test_a_plugin_returning_the_wrong_shape_is_named():
    scenario, term_id = broken_term_scenario(lambda ctx, value: value[:, :1])
    with pytest.raises(PluginFailure, match=rf"controller\.terms\.{term_id} .*returned acceleration of "
                                            r"shape \(1, 1, 2\), expected \(1, 4, 2\)"):
        formation.simulate(scenario)


def test_debug_shows_the_traceback_and_the_default_does_not(tmp_path):
    missing = str(tmp_path / "missing.yaml")
    code, _, err = cli("simulate", missing)
    assert code == 2 and "Traceback" not in err and err.count("\n") == 1
    code, _, err = cli("--debug", "simulate", missing)
    assert code == 2 and "Traceback" in err and err.rstrip().splitlines()[-1].startswith("formation: error:")
    code, _, err = cli("simulate", missing, env={"FORMATION_DEBUG": "1"})
    assert code == 2 and "Traceback" in err


def test_toolkit_errors_are_value_errors():
    with pytest.raises(ValueError):
        formation.load_scenario("no-such-scenario-here")
    with pytest.raises(ValueError):
        run_study(formation.load_scenario("paper"), "no-such-method", {}, 1, 0)


def test_no_signal_handler_is_left_behind(capped):
    before = signal.getsignal(signal.SIGINT), signal.getsignal(signal.SIGTERM)
    run_study(capped, "ga", GA, 6, 0)
    assert (signal.getsignal(signal.SIGINT), signal.getsignal(signal.SIGTERM)) == before
