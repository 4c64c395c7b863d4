"""Execution backends: where a batch of simulations runs.

Every simulation the toolkit makes goes through one small protocol: a
:class:`Job` is a scenario (as plain data), design vectors ``(R, n)`` and,
optionally, one initial state per row; :meth:`Executor.run` returns one
:class:`~formation.engine.numpy_engine.Outcome` per job. An executor splits a job's rows
into chunks big enough to amortise transport and runs them

``InProcess``
    in this process, on the engine's threads (the default);
``ProcessPool``
    in ``workers`` local processes (``--workers N``);
``DaskExecutor``
    on a Dask cluster: ``local:N`` starts a ``distributed.LocalCluster`` of N
    worker processes, ``tcp://HOST:PORT`` joins a running scheduler
    (``pip install "formation-toolkit[dask]"``).

A worker rebuilds the scenario from its plain tree once (cached by digest)
and loads the compiled kernels once, when it starts; :meth:`Executor.warm`
builds a study's step loop on every Dask worker at connect (a worker that
joins later builds it on its first chunk). A scheduler lost mid-run, or a
dead pool process, raises :class:`~formation.errors.ExecutorLost` (a
study's interruption: the best so far is kept). Each candidate is
simulated on its own from its first step to its own stop, so a result never
depends on which chunk, worker or thread ran it: every executor gives the
same numbers bit for bit.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
import time
from dataclasses import dataclass
from typing import Any

import numpy as np

from formation.engine.numpy_engine import Outcome
from formation.errors import ExecutorError, ExecutorLost

DASK_HINT = 'the Dask backend needs dask.distributed: pip install "formation-toolkit[dask]"'


@dataclass
class Job:
    """Rows to simulate on one scenario.

    Attributes
    ----------
    tree : dict
        The scenario as plain data, without its ``uncertainty`` section.
    source : str
        Where it came from (messages only).
    design : ndarray, shape (R, n)
        Raw design vectors.
    initial_positions, initial_velocities : ndarray, shape (R, A, D), or None
        One initial state per row; ``None``: the scenario's own.
    settling_cap : float or None
        Stop a row once its settling time reaches this (s).
    scenario : Scenario or None
        The built scenario, when the caller has it (never sent to a worker).
    backend : str or None
        ``numpy``, ``compiled`` or ``auto`` (:func:`formation.engine.backends.choose`;
        ``None``: the environment's choice).
    """

    tree: dict
    source: str
    design: np.ndarray
    initial_positions: np.ndarray | None = None
    initial_velocities: np.ndarray | None = None
    settling_cap: float | None = None
    scenario: Any = None
    backend: str | None = None

    def __len__(self) -> int:
        return len(self.design)

    @property
    def digest(self) -> str:
        text = json.dumps([self.tree, self.source], sort_keys=True, default=repr)
        return hashlib.sha256(text.encode("utf-8")).hexdigest()

    def rows(self, start: int, stop: int) -> "Job":
        def part(array):
            return None if array is None else array[start:stop]
        return dataclasses.replace(self, design=self.design[start:stop],
                                   initial_positions=part(self.initial_positions),
                                   initial_velocities=part(self.initial_velocities))

    def __getstate__(self):
        state = dict(self.__dict__)
        state["scenario"] = None       # workers rebuild it from the tree
        return state


def job_for(scenario, design: np.ndarray, positions=None, velocities=None,
            backend: str | None = None) -> Job:
    """A job simulating ``design`` ``(R, n)`` on ``scenario`` (initial states optional)."""
    tree = {k: v for k, v in scenario.tree.items() if k != "uncertainty"}
    return Job(tree, scenario.source, np.asarray(design, dtype=np.float64), positions, velocities,
               scenario.model.settling_cap, scenario, backend)


_SCENARIOS: dict[str, Any] = {}
"""A worker's scenarios, built once per digest."""


def _scenario_of(job: Job):
    """``job``'s scenario: its own, else built from its tree once per digest."""
    scenario = job.scenario
    if scenario is None:
        digest = job.digest
        scenario = _SCENARIOS.get(digest)
        if scenario is None:
            from formation.scenario.loading import build

            scenario = _SCENARIOS[digest] = build(job.tree, job.source)
    return scenario


def run_job(job: Job, threads: int | None = None) -> Outcome:
    """Simulate every row of ``job`` on its backend (the function a worker runs)."""
    from formation.engine.backends import choose

    scenario = _scenario_of(job)
    model = scenario.model
    changes = {"settling_cap": job.settling_cap}
    if job.initial_positions is not None:
        changes.update(initial_positions=job.initial_positions,
                       initial_velocities=job.initial_velocities)
    model = dataclasses.replace(model, **changes)
    params = scenario.candidate_params(scenario.design.as_batch(job.design))
    return choose(model, job.backend, threads).run(model, params)


def run_job_serial(job: Job) -> Outcome:
    """:func:`run_job` on one thread (a worker process must not oversubscribe its core)."""
    return run_job(job, threads=1)


def warm_worker() -> float:
    """Load the compiled kernels into a worker once; returns the seconds it took."""
    from formation.engine import fast

    return fast.warmup() if fast.available() else 0.0


def _started(index: int) -> int:
    return index


def concat_outcomes(parts: list[Outcome]) -> Outcome:
    """One outcome of the rows of ``parts``, in order."""
    if len(parts) == 1:
        return parts[0]
    names = list(parts[0].metrics)
    return Outcome(metrics={n: np.concatenate([p.metrics[n] for p in parts]) for n in names},
                   settled=np.concatenate([p.settled for p in parts]),
                   failure=[f for p in parts for f in p.failure],
                   steps=np.concatenate([p.steps for p in parts]),
                   partial=np.concatenate([p.partial for p in parts]), traces=None)


class Executor:
    """Runs jobs; subclasses implement :meth:`_map` over chunks.

    Attributes
    ----------
    workers : int
        Processes (or threads, in process) that share the work.
    name : str
        What the CLI reports (``in-process``, ``process-pool:2``, ``dask:tcp://...``).
    """

    workers: int = 1
    name: str = "executor"
    chunks_per_worker = 4
    min_chunk = 16

    def run(self, jobs: list[Job]) -> list[Outcome]:
        """One outcome per job, rows in order."""
        chunks, owners = [], []
        total = sum(len(job) for job in jobs)
        size = max(self.min_chunk, math.ceil(total / (self.workers * self.chunks_per_worker)))
        for j, job in enumerate(jobs):
            for start in range(0, len(job), size):
                chunks.append(job.rows(start, start + size))
                owners.append(j)
        results = self._map(chunks) if chunks else []
        out = []
        for j in range(len(jobs)):
            parts = [r for r, owner in zip(results, owners) if owner == j]
            out.append(concat_outcomes(parts))
        return out

    def _map(self, chunks: list[Job]) -> list[Outcome]:
        raise NotImplementedError

    def warm(self, job: Job) -> None:
        """Load (or compile) ``job``'s step loop where it will run, before the first batch
        (nothing to do here: the first batch does it)."""

    def close(self) -> None:
        """Release workers (nothing to do in process)."""

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


class InProcess(Executor):
    """This process, the compiled path on ``threads`` threads (default: all)."""

    name = "in-process"
    min_chunk = 1 << 62     # one engine call per job: the engine spreads it over its threads

    def __init__(self, threads: int | None = None):
        self.threads = threads

    def _map(self, chunks):
        return [run_job(chunk, self.threads) for chunk in chunks]


class ProcessPool(Executor):
    """``workers`` local processes, one compiled thread each."""

    def __init__(self, workers: int):
        import multiprocessing
        from concurrent.futures import ProcessPoolExecutor

        if workers < 1:
            raise ExecutorError(f"--workers: expected an integer >= 1, got {workers}")
        self.workers = workers
        self.name = f"process-pool:{workers}"
        # spawn: a forked child would inherit numba's thread pool in an undefined state
        self._pool = ProcessPoolExecutor(max_workers=workers, initializer=warm_worker,
                                         mp_context=multiprocessing.get_context("spawn"))
        # start every worker now (each loads the kernels once), not on the first batch
        from concurrent.futures.process import BrokenProcessPool

        try:
            list(self._pool.map(_started, range(workers)))
        except BrokenProcessPool as exc:
            self._pool.shutdown(wait=True, cancel_futures=True)
            raise ExecutorLost(f"a worker process of --workers {workers} died while starting "
                               f"(BrokenProcessPool)") from exc

    def _map(self, chunks):
        from concurrent.futures.process import BrokenProcessPool

        try:
            return list(self._pool.map(run_job_serial, chunks))
        except BrokenProcessPool as exc:
            raise ExecutorLost(f"a worker process of --workers {self.workers} died mid-run "
                               f"(BrokenProcessPool)") from exc

    def close(self) -> None:
        self._pool.shutdown(wait=True, cancel_futures=True)   # a broken pool returns at once


class DaskExecutor(Executor):
    """A Dask cluster: ``local:N`` (a LocalCluster of N processes) or ``tcp://HOST:PORT``.

    Parameters
    ----------
    scheduler : str
        The ``--scheduler`` address, checked before anything connects
        (:func:`formation.execution.cluster.parse_scheduler`).
    timeout : float
        ``--connect-timeout``: seconds to reach and join the scheduler.
    wait_workers : float
        ``--wait-workers``: seconds to wait for a first worker (at connect and
        whenever none is left mid-run).
    dashboard : bool
        ``local:N`` only: serve Dask's dashboard (on 127.0.0.1, any free port).
    say : callable, optional
        ``say(line)``: told while waiting, how many workers are connected, what
        warming does (the CLI prints it on stderr).
    """

    def __init__(self, scheduler: str, timeout: float = 3.0, wait_workers: float = 60.0,
                 dashboard: bool = False, say=None):
        from formation.execution import cluster

        address = cluster.parse_scheduler(scheduler)
        if dashboard and address.kind != "local":
            raise ExecutorError("--dashboard: only with --scheduler local:N (a running scheduler "
                                "serves its own)")
        try:
            import distributed
        except ImportError:
            raise ExecutorError(DASK_HINT) from None
        self._say = say or (lambda line: None)
        self._cluster, self._client = None, None
        self.wait_workers = wait_workers
        self.name = f"dask:{address.text}"
        try:
            if address.kind == "local":
                self._cluster = distributed.LocalCluster(
                    n_workers=address.count, threads_per_worker=1, processes=True,
                    host="127.0.0.1", silence_logs=50,
                    # the scheduler serves HTTP (health) even without a dashboard: on loopback,
                    # a free port (no "8787 is already in use"); the dashboard only if asked
                    dashboard_address="127.0.0.1:0", scheduler_kwargs={"dashboard": dashboard})
                self._client = distributed.Client(self._cluster)
            else:
                self._client = cluster.connect(address, timeout)
            self._address = address.text
            workers = cluster.await_workers(self._client, address.text, wait_workers, self._say)
            cluster.check_workers(self._client, workers)
            self._client.run(warm_worker)
        except BaseException:
            self.close()
            raise
        self.workers = max(1, sum(self._client.nthreads().values()))

    def warm(self, job: Job) -> None:
        """Build ``job``'s scenario and load (or compile) its step loop on every worker now."""
        states = self._client.run(loop_state, job)
        if not states or all(state == "numpy" for state in states.values()):
            return
        compiling = sum(state == "compile" for state in states.values())
        n = len(states)
        self._say(f"compiling the step loop on {compiling} of {n} workers (cached for later runs) ..."
                  if compiling else f"loading the step loop on {n} worker{'s' if n != 1 else ''} ...")
        start = time.perf_counter()
        self._client.run(warm_job, job)
        self._say(f"step loop ready on {n} worker{'s' if n != 1 else ''} in "
                  f"{time.perf_counter() - start:.1f} s")

    def _map(self, chunks):
        futures = self._client.map(run_job_serial, chunks, pure=False)
        try:
            self._await(futures)
            return self._client.gather(futures)
        except ExecutorLost:
            raise
        except Exception as exc:
            if type(exc).__name__ == "KilledWorker":     # workers died running one chunk
                raise ExecutorLost(f"workers of {self._address} died running a chunk "
                                   f"(KilledWorker: {_first_line(exc)[:120]})") from exc
            if any(future.status == "error" for future in futures):
                raise                   # a task's own error (a plug-in's), not the cluster's
            raise ExecutorLost(f"lost the Dask scheduler {self._address} mid-run "
                               f"({type(exc).__name__})") from exc
        finally:
            try:
                self._client.cancel(futures)
            except Exception:           # a lost scheduler: nothing to cancel there
                pass

    def _await(self, futures) -> None:
        """Until every future is done; :class:`ExecutorLost` once no worker is left for
        ``wait_workers`` seconds."""
        from distributed import wait

        alone_since = None
        while True:
            try:
                wait(futures, timeout=1.0)
                return
            except TimeoutError:
                pass
            if self._client.status != "running" or self._client.nthreads():
                alone_since = None
                continue
            alone_since = alone_since or time.monotonic()
            if time.monotonic() - alone_since > self.wait_workers:
                raise ExecutorLost(f"no worker left on {self._address} for {self.wait_workers:g} s "
                                   f"(--wait-workers)")

    def close(self) -> None:
        for part in (self._client, self._cluster):
            if part is not None:
                try:
                    part.close()
                except Exception:       # a lost scheduler cannot be told goodbye
                    pass


def _first_line(exc: BaseException) -> str:
    text = str(exc).strip()
    return text.splitlines()[0] if text else "no message"


def loop_state(job: Job) -> str:
    """On a worker: ``compile`` (the job's step loop is in no cache), ``ready`` or ``numpy``."""
    from formation.engine import fast
    from formation.engine.backends import NumpyBackend, choose

    model = _scenario_of(job).model
    if isinstance(choose(model, job.backend, 1), NumpyBackend) or not fast.supports(model):
        return "numpy"
    return "ready" if fast.ready(model) else "compile"


def warm_job(job: Job) -> float:
    """On a worker: build ``job``'s scenario and load or compile its step loop; the seconds taken."""
    from formation.engine import fast

    model = _scenario_of(job).model
    return fast.warmup(model) if fast.available() and fast.supports(model) else 0.0


def make_executor(workers: int | None = None, scheduler: str | None = None,
                  connect_timeout: float = 3.0, wait_workers: float = 60.0,
                  dashboard: bool = False, say=None) -> Executor:
    """The executor for ``--workers`` / ``--scheduler`` (neither: in process).

    Parameters
    ----------
    workers : int, optional
        Local worker processes.
    scheduler : str, optional
        ``local:N`` or ``tcp://HOST:PORT`` (see :class:`DaskExecutor`).
    connect_timeout, wait_workers : float
        Seconds to join the scheduler, and to wait for a first worker.
    dashboard : bool
        Serve Dask's dashboard (``local:N`` only; off by default).
    say : callable, optional
        ``say(line)``: the cluster's status lines.

    Raises
    ------
    ExecutorError
        A bad option, an unreachable scheduler, Dask missing.
    ClusterFailure
        No worker joined in time, or a worker lacks the toolkit.
    """
    if workers is not None and scheduler is not None:
        raise ExecutorError("--workers and --scheduler: expected one of them, not both")
    if scheduler is not None:
        return DaskExecutor(scheduler, connect_timeout, wait_workers, dashboard, say)
    if dashboard:
        raise ExecutorError("--dashboard: only with --scheduler local:N")
    if workers is not None:
        return ProcessPool(int(workers))
    return InProcess()
