"""Execution backends: the same numbers in process, on a process pool and on Dask."""

from __future__ import annotations

import dataclasses
import os
import shutil
import subprocess
import sys
import time

import numpy as np
import pytest

import formation
from formation.execution.executors import (DaskExecutor, ExecutorError, InProcess, Job, ProcessPool,
                                 job_for, make_executor)
from formation.scenario.robust_spec import RobustSpec
from formation.robust.evaluation import evaluate
from formation.studies.optimisation_run import run_study

FMINCON = [24.0777, 0.0021, 66.2946, 16.8299, 22.0434, 50.8013]


def robust_study(executor):
    scenario = formation.load_scenario("paper", overrides={"objective.failure": "constraint"})
    spec = dataclasses.replace(scenario.objective, robust=RobustSpec(draws=8, seed=3))
    result, problem = run_study(scenario, "ga", {"pop_size": 12}, 36, 0, None, spec=spec,
                                executor=executor)
    return result, problem


def evaluations(problem):
    return problem.best.design, problem.history


@pytest.fixture(scope="module")
def in_process():
    return robust_study(InProcess())


def test_chunks_give_the_rows_of_one_call():
    scenario = formation.load_scenario("paper")
    rng = np.random.default_rng(1)
    design = rng.uniform(scenario.design.lower, scenario.design.upper, (37, 6))
    whole = InProcess().run([job_for(scenario, design)])[0]

    class Chunked(InProcess):
        workers, min_chunk = 3, 1

    parts = Chunked().run([job_for(scenario, design)])[0]
    for name in whole.metrics:
        np.testing.assert_array_equal(whole.metrics[name], parts.metrics[name])
    assert whole.failure == parts.failure
    np.testing.assert_array_equal(whole.steps, parts.steps)


def test_a_job_travels_without_its_scenario():
    import pickle

    job = job_for(formation.load_scenario("paper"), np.array([FMINCON]))
    copy = pickle.loads(pickle.dumps(job))
    assert copy.scenario is None and copy.digest == job.digest
    from formation.execution.executors import run_job

    assert run_job(copy).metrics["settling_time"][0] == run_job(job).metrics["settling_time"][0]


def test_process_pool_gives_identical_results(in_process):
    with ProcessPool(2) as pool:
        pooled = robust_study(pool)
    assert in_process[0].best_objective == pooled[0].best_objective
    np.testing.assert_array_equal(in_process[0].best_design, pooled[0].best_design)
    np.testing.assert_array_equal(in_process[0].history, pooled[0].history)


def test_dask_local_cluster_gives_identical_results(in_process):
    with DaskExecutor("local:2") as cluster:
        assert cluster.workers == 2
        remote = robust_study(cluster)
    np.testing.assert_array_equal(in_process[0].history, remote[0].history)
    np.testing.assert_array_equal(in_process[0].best_design, remote[0].best_design)


def _scheduler_address(address_file, timeout):
    """The address in a scheduler file, once the scheduler has finished writing it.

    ``dask scheduler`` creates the file before it writes the JSON, so a file that
    exists may still be empty or partial for a moment.
    """
    import json

    deadline = time.monotonic() + timeout
    while True:
        try:
            return json.loads(address_file.read_text())["address"]
        except (FileNotFoundError, json.JSONDecodeError, KeyError):
            if time.monotonic() > deadline:
                raise
            time.sleep(0.2)


def test_dask_scheduler_and_worker_processes_on_loopback(tmp_path):
    dask = shutil.which("dask", path=os.path.dirname(sys.executable)) or shutil.which("dask")
    assert dask is not None, "the dask command comes with distributed"
    address_file = tmp_path / "scheduler.json"
    common = ["--no-dashboard"]
    scheduler = subprocess.Popen([dask, "scheduler", "--host", "127.0.0.1", "--port", "0",
                                  "--scheduler-file", str(address_file), *common],
                                 stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    worker = None
    try:
        address = _scheduler_address(address_file, timeout=60)
        assert address.startswith("tcp://127.0.0.1:")
        worker = subprocess.Popen([dask, "worker", "--scheduler-file", str(address_file),
                                   "--nthreads", "1", "--nworkers", "2", *common],
                                  stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        from distributed import Client

        with Client(address, timeout=60) as client:
            client.wait_for_workers(2, timeout=60)
        scenario = formation.load_scenario("paper")
        local = evaluate(scenario, FMINCON, draws=24, seed=9)
        with make_executor(scheduler=address) as cluster:
            remote = evaluate(scenario, FMINCON, draws=24, seed=9, executor=cluster)
        np.testing.assert_array_equal(local.settling_time, remote.settling_time)
        assert local.failure == remote.failure
    finally:
        for process in (worker, scheduler):
            if process is not None:
                process.terminate()
                process.wait(timeout=30)


def test_bad_executor_options_are_one_line_errors():
    with pytest.raises(ExecutorError, match="local:N or tcp://HOST:PORT"):
        make_executor(scheduler="localhost:8786")
    with pytest.raises(ExecutorError, match="expected an integer >= 1"):
        make_executor(scheduler="local:0")
    with pytest.raises(ExecutorError, match="not both"):
        make_executor(workers=2, scheduler="local:2")
    with pytest.raises(ExecutorError, match="cannot reach"):
        DaskExecutor("tcp://127.0.0.1:9", timeout=2)


def test_missing_dask_says_how_to_install(monkeypatch):
    monkeypatch.setitem(sys.modules, "distributed", None)
    with pytest.raises(ExecutorError, match=r'pip install "formation-toolkit\[dask\]"'):
        DaskExecutor("local:1")


def test_job_rows_slice_every_array():
    design = np.arange(12.0).reshape(2, 6)
    states = np.zeros((2, 4, 2))
    job = Job({}, "x", design, states, states + 1, 5.0)
    part = job.rows(1, 2)
    assert part.design.shape == (1, 6) and part.initial_velocities[0, 0, 0] == 1.0
    assert part.settling_cap == 5.0


def test_every_error_type_pickles_whole():
    """A worker's error crosses to the caller by pickle: every field, the same message."""
    import pickle

    from formation.errors import PluginFailure, ScenarioError, StudyInterrupted

    interrupted = StudyInterrupted(15)
    interrupted.result, interrupted.out = {"best": 34.0}, "runs/ga"
    errors = [ScenarioError("expected a number > 0", "time.dt", "s.yaml", 4),
              PluginFailure("controller.terms.swirl", "swirl", "formation-gusts",
                            "ValueError: no", group="terms"),
              interrupted]
    for error in errors:
        error.add_note("while evaluating batch 3")
        copy = pickle.loads(pickle.dumps(error))
        assert type(copy) is type(error) and str(copy) == str(error)
        assert vars(copy) == vars(error) and copy.__notes__ == ["while evaluating batch 3"]


def test_a_plugin_failure_in_a_worker_process_reaches_the_caller():
    """Before, its constructor could not be rebuilt: the caller got BrokenProcessPool."""
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor

    from formation.errors import PluginFailure
    from raising_kernels import fail_in_a_worker

    with ProcessPoolExecutor(1, mp_context=multiprocessing.get_context("spawn")) as pool:
        with pytest.raises(PluginFailure) as caught:
            pool.submit(fail_in_a_worker).result()
        assert pool.submit(abs, -2).result() == 2        # the pool stays usable
    assert (caught.value.place, caught.value.what) == ("controller.terms.swirl", "ValueError: no")


def test_a_workers_error_reaches_the_caller_and_the_pool_stays_usable():
    from formation.errors import ScenarioError

    scenario = formation.load_scenario("paper", overrides={"time.horizon": 5.0})
    good = job_for(scenario, np.array([FMINCON]))
    bad = dataclasses.replace(good, tree={**good.tree, "time": {**good.tree["time"], "dt": -1.0}},
                              scenario=None)
    from formation.scenario.loading import build

    with pytest.raises(ScenarioError) as here:
        build(bad.tree, bad.source)
    assert "time.dt" in str(here.value)
    with ProcessPool(1) as pool:
        with pytest.raises(ScenarioError) as there:     # not BrokenProcessPool
            pool.run([bad])
        outcome, = pool.run([good])
    assert str(there.value) == str(here.value) and vars(there.value) == vars(here.value)
    assert outcome.metrics["settling_time"].shape == (1,)
