"""A cluster that fails politely (issue 25): real schedulers, workers and servers on loopback.

Every failure is one ``formation: error:`` line naming the option at fault, with
the exit code of its kind, within a wall-time bound; a lost executor mid-run
writes result.json (marked interrupted) and best.yaml like a Ctrl-C does.
"""

from __future__ import annotations

import http.server
import json
import os
import signal
import socket
import subprocess
import sys
import threading
import time

import pytest

from cli_runner import assert_refused, run

FORMATION = [sys.executable, "-m", "formation.cli.main"]


def _closed_port() -> int:
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        return sock.getsockname()[1]


def _errors(err: str) -> list[str]:
    return [line for line in err.splitlines() if line.startswith("formation: error:")]


@pytest.mark.parametrize("address, why", [
    ("tcp://127.0.0.1:8790x", "port '8790x'"),
    ("tcp://127.0.0.1", "no HOST:PORT"),
    ("tcp://127.0.0.1:0", "port '0'"),
    ("tcp://127.0.0.1:65536", "port '65536'"),
    ("tls://127.0.0.1:8786", "tls:// needs certificates"),
    ("ws://127.0.0.1:8786", "not supported"),
    ("127.0.0.1:8786", "expected local:N or tcp://HOST:PORT"),
    ("garbage", "expected local:N or tcp://HOST:PORT"),
    ("local:two", "local:N: expected an integer >= 1"),
])
def test_a_bad_address_is_one_line_before_any_connection(address, why):
    start = time.monotonic()
    assert_refused(("evaluate", "paper", "--draws", "2", "--scheduler", address), why)
    assert_refused(("evaluate", "paper", "--draws", "2", "--scheduler", address), "--scheduler")
    assert time.monotonic() - start < 5


def test_good_addresses_are_parsed_without_connecting():
    from formation.execution.cluster import parse_scheduler

    ipv6 = parse_scheduler("tcp://[::1]:8786")
    assert (ipv6.kind, ipv6.host, ipv6.port) == ("tcp", "::1", 8786)
    named = parse_scheduler(" tcp://scheduler.example:8786 ")
    assert (named.host, named.port, named.text) == ("scheduler.example", 8786,
                                                    "tcp://scheduler.example:8786")
    local = parse_scheduler("local:3")
    assert (local.kind, local.count) == ("local", 3)


def test_a_lost_executor_is_an_interruption_that_exits_1():
    import pickle

    from formation.errors import ExecutorLost, StudyInterrupted

    lost = pickle.loads(pickle.dumps(ExecutorLost("lost the Dask scheduler tcp://h:1 mid-run")))
    assert isinstance(lost, StudyInterrupted) and not isinstance(lost, Exception)
    assert (lost.exit_code, lost.name, lost.what) == (
        1, "executor lost", "lost the Dask scheduler tcp://h:1 mid-run")


def test_a_closed_port_is_one_line_at_once():
    port = _closed_port()
    start = time.monotonic()
    assert_refused(("evaluate", "paper", "--draws", "2", "--scheduler", f"tcp://127.0.0.1:{port}"),
                   "cannot reach it (Connection refused)")
    assert time.monotonic() - start < 5


@pytest.fixture
def http_server():
    server = http.server.ThreadingHTTPServer(("127.0.0.1", 0), http.server.BaseHTTPRequestHandler)
    thread = threading.Thread(target=server.serve_forever, daemon=True)
    thread.start()
    yield server.server_address[1]
    server.shutdown()
    server.server_close()


def test_an_http_server_is_not_a_scheduler_in_one_line(http_server):
    start = time.monotonic()
    assert_refused(("evaluate", "paper", "--draws", "2", "--scheduler",
                    f"tcp://127.0.0.1:{http_server}"), "--scheduler")
    assert time.monotonic() - start < 5


def test_a_server_that_speaks_first_and_is_not_dask_is_named():
    server = socket.socket()
    server.bind(("127.0.0.1", 0))
    server.listen(1)

    def greet():
        conn, _ = server.accept()
        conn.sendall(b"SSH-2.0-OpenSSH_9.6\r\n")
        time.sleep(2)
        conn.close()

    threading.Thread(target=greet, daemon=True).start()
    try:
        start = time.monotonic()
        assert_refused(("evaluate", "paper", "--draws", "2", "--scheduler",
                        f"tcp://127.0.0.1:{server.getsockname()[1]}"), "not a Dask scheduler")
        assert time.monotonic() - start < 5
    finally:
        server.close()


def test_connect_timeout_is_an_option_with_a_range():
    assert_refused(("evaluate", "paper", "--scheduler", "local:1", "--connect-timeout", "0"),
                   "--connect-timeout")
    assert_refused(("evaluate", "paper", "--dashboard", "--scheduler", "tcp://127.0.0.1:1"),
                   "--dashboard")


@pytest.fixture
def scheduler(tmp_path):
    """A ``dask scheduler`` process on loopback; yields its address, then stops it."""
    address_file = tmp_path / "scheduler.json"
    process = subprocess.Popen([sys.executable, "-m", "distributed.cli.dask_scheduler", "--host",
                                "127.0.0.1", "--port", "0", "--no-dashboard",
                                "--scheduler-file", str(address_file)],
                               stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    deadline = time.monotonic() + 30
    while True:
        try:
            address = json.loads(address_file.read_text())["address"]
            break
        except (FileNotFoundError, json.JSONDecodeError, KeyError):
            assert time.monotonic() < deadline and process.poll() is None
            time.sleep(0.1)
    yield address, process
    if process.poll() is None:
        process.terminate()
        process.wait(timeout=30)


def _worker(address, env=None, preload=None):
    return subprocess.Popen([sys.executable, "-m", "distributed.cli.dask_worker", address,
                             "--nthreads", "1", "--nworkers", "1", "--no-dashboard",
                             *(["--preload", str(preload)] if preload else [])],
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                            env={**os.environ, **(env or {})})


def test_no_worker_is_said_and_bounded(scheduler):
    address, _ = scheduler
    start = time.monotonic()
    code, out, err = run("evaluate", "paper", "--draws", "2", "--scheduler", address,
                         "--wait-workers", "1")
    assert time.monotonic() - start < 5
    assert code == 1
    assert err.splitlines()[0].startswith("formation: waiting up to 1 s (--wait-workers)")
    assert _errors(err) == [err.splitlines()[-1]]
    assert "--wait-workers: no worker joined" in err and err.count("\n") == 2


def test_ctrl_c_while_waiting_for_workers_exits_130(scheduler):
    address, _ = scheduler
    # a terminal's Ctrl-C: SIGINT as the user's shell leaves it (the test process may have
    # inherited it ignored, and a child keeps an ignored SIGINT ignored)
    process = subprocess.Popen([*FORMATION, "evaluate", "paper", "--draws", "2", "--scheduler",
                                address, "--wait-workers", "60"],
                               stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                               preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    before = []                          # a notice (e.g. a compile) may come first
    while not before or ("waiting up to 60 s" not in before[-1] and before[-1]):
        before.append(process.stderr.readline())
    assert "waiting up to 60 s" in before[-1]
    start = time.monotonic()
    process.send_signal(signal.SIGINT)
    rest = process.communicate(timeout=30)[1]
    assert time.monotonic() - start < 10     # a loaded machine: the client's shutdown takes seconds
    assert process.returncode == 130
    assert rest.strip().splitlines() == ["formation: error: interrupted"]   # after click's ^C line


def test_a_worker_without_the_toolkit_is_named_with_the_module_it_misses(scheduler, tmp_path):
    address, _ = scheduler
    hide = tmp_path / "without_formation.py"     # a worker's Python without the toolkit
    hide.write_text("import sys\nsys.modules['formation'] = None\n")
    worker = _worker(address, preload=hide)
    try:
        code, out, err = run("evaluate", "paper", "--draws", "2", "--scheduler", address,
                             "--wait-workers", "30")
    finally:
        worker.terminate()
        worker.wait(timeout=30)
    assert code == 1
    errors = _errors(err)
    assert len(errors) == 1 and errors[0] == err.splitlines()[-1]
    assert "worker tcp://127.0.0.1:" in errors[0]
    assert "cannot import formation (" in errors[0]


def _rows(directory) -> int:
    try:
        return max(0, len((directory / "evaluations.csv").read_text().splitlines()) - 1)
    except FileNotFoundError:
        return 0


def _until_rows(process, directory, timeout=120):
    deadline = time.monotonic() + timeout
    while _rows(directory) == 0:
        assert process.poll() is None, process.communicate()
        assert time.monotonic() < deadline
        time.sleep(0.2)


STUDY = ["optimize", "paper", "--method", "ga", "--option", "pop_size=8", "--budget", "100000"]


def _assert_kept_as_interrupted(directory, err):
    errors = _errors(err)
    assert len(errors) == 1 and errors[0] == err.splitlines()[-1], err
    assert "the same command resumes" in errors[0]
    assert "Traceback" not in err and "distributed" not in err.replace("dask", ""), err
    summary = json.loads((directory / "result.json").read_text())
    assert summary["interrupted"] == "executor lost"
    assert (directory / "best.yaml").is_file()
    return errors[0]


def test_a_lost_scheduler_keeps_the_best_so_far(scheduler, tmp_path):
    address, process = scheduler
    worker = _worker(address, {"FORMATION_ENGINE": "numpy"})
    out = tmp_path / "run"
    study = subprocess.Popen([*FORMATION, *STUDY, "--scheduler", address, "--out", str(out)],
                             stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        _until_rows(study, out)
        process.kill()
        _, err = study.communicate(timeout=60)
    finally:
        worker.kill()
        worker.wait(timeout=30)
    assert study.returncode == 1
    line = _assert_kept_as_interrupted(out, err)
    assert f"lost the Dask scheduler {address}" in line


def test_a_killed_pool_process_keeps_the_best_so_far(tmp_path):
    import psutil

    out = tmp_path / "run"
    study = subprocess.Popen([*FORMATION, *STUDY, "--workers", "2", "--out", str(out)],
                             stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                             env={**os.environ, "FORMATION_ENGINE": "numpy"})
    _until_rows(study, out)
    children = [p for p in psutil.Process(study.pid).children()
                if "spawn_main" in " ".join(p.cmdline())]
    assert children
    children[0].kill()
    _, err = study.communicate(timeout=60)
    assert study.returncode == 1
    line = _assert_kept_as_interrupted(out, err)
    assert "a worker process of --workers 2 died" in line


def test_a_local_cluster_serves_no_dashboard_unless_asked():
    from formation.execution.executors import DaskExecutor

    import urllib.error
    import urllib.request

    def status(cluster):
        link = cluster._cluster.dashboard_link
        assert link.startswith("http://127.0.0.1:") and ":8787/" not in link
        try:
            return urllib.request.urlopen(link, timeout=10).status
        except urllib.error.HTTPError as error:
            return error.code

    with DaskExecutor("local:1") as quiet:
        assert status(quiet) == 404
    with DaskExecutor("local:1", dashboard=True) as shown:
        assert status(shown) == 200


def test_workers_are_warmed_at_connect_and_said_so(scheduler):
    address, _ = scheduler
    worker = _worker(address)
    try:
        code, out, err = run("evaluate", "paper", "--draws", "2", "--scheduler", address,
                             "--wait-workers", "30", "--json")
    finally:
        worker.terminate()
        worker.wait(timeout=30)
    assert code == 0, err
    lines = err.splitlines()
    assert lines[0] in ("formation: 1 worker connected to " + address,) or "waiting" in lines[0]
    assert any(line.startswith(("formation: loading the step loop on 1 worker",
                                "formation: compiling the step loop on 1 of 1 workers"))
               for line in lines), err
    assert any(line.startswith("formation: step loop ready on 1 worker") for line in lines), err
    assert json.loads(out)


def test_a_lost_executor_keeps_the_records_and_the_same_study_resumes_exactly(tmp_path):
    """ExecutorLost on the third batch: result.json and best.yaml as for Ctrl-C; resuming on a
    working executor gives the rows of a study never interrupted."""
    import csv

    import formation
    from formation.errors import ExecutorLost
    from formation.execution.executors import InProcess
    from formation.studies.optimisation_run import run_study

    class Dies(InProcess):
        calls = 0

        def _map(self, chunks):
            Dies.calls += 1
            if Dies.calls == 3:
                raise ExecutorLost("lost the Dask scheduler tcp://127.0.0.1:1 mid-run (test)")
            return super()._map(chunks)

    scenario = formation.load_scenario("paper", overrides={"objective.cap": 60.0})
    out, whole = tmp_path / "lost", tmp_path / "whole"
    with pytest.raises(ExecutorLost) as lost:
        run_study(scenario, "ga", {"pop_size": 6}, 30, 1, out, executor=Dies())
    summary = json.loads((out / "result.json").read_text())
    assert summary["interrupted"] == "executor lost" and "(test)" in summary["reason"]
    assert lost.value.result.evaluations == summary["evaluations"] > 0
    assert formation.load_scenario(out / "best.yaml").design.initial.tolist() == \
        summary["best_design"]
    run_study(scenario, "ga", {"pop_size": 6}, 30, 1, out, executor=InProcess())
    run_study(scenario, "ga", {"pop_size": 6}, 30, 1, whole, executor=InProcess())

    def rows(path):
        with open(path / "evaluations.csv", newline="", encoding="utf-8") as stream:
            return [row[:-1] for row in csv.reader(stream)]     # without the wall time

    assert rows(out) == rows(whole)
