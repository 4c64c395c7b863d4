"""Drivers: the serial and the parallel loop over candidates, and their Python entry points.

Candidates are simulated independently, each from its first step to its own
stop (no compaction needed). The parallel driver hands candidates to
``threads`` workers through an atomic counter (load balancing for runs of
very different lengths); which thread runs a candidate never changes its
numbers, so results are bit-identical for any thread count.
"""

from __future__ import annotations

import threading

import numpy as np

from ..engine import CandidateParams, Model, Outcome
from .codes import N_F, N_I, O_REASON, O_SETTLED, O_STEPS
from .jit import DRIVER, PARALLEL, cgutils, intrinsic, kernel, numba, prange, types
from .kernels_loop import _simulate_one
from .npmath import power_loop
from .packing import pack


@intrinsic
def _fetch_add(typingctx, array, index, value):
    """Atomically ``old = array[index]; array[index] += value; return old`` (int64)."""
    sig = types.int64(array, types.intp, types.int64)

    def codegen(context, builder, signature, args):
        array_type = signature.args[0]
        view = context.make_array(array_type)(context, builder, args[0])
        pointer = cgutils.get_item_pointer(context, builder, array_type, view, [args[1]])
        return builder.atomic_rmw("add", pointer, args[2], "seq_cst")

    return sig, codegen


@kernel(DRIVER)
def _run_serial(positions, velocities, gains, tune, switch, term_kind, term_par, term_vec, points,
                units, arrive, centers, radii, check_kind, check_par, metric_kind, metric_par, fpar,
                ipar, out_values, out_ints):
    for b in range(positions.shape[0]):
        _simulate_one(b, positions, velocities, gains, tune, switch, term_kind, term_par, term_vec,
                      points, units, arrive, centers, radii, check_kind, check_par, metric_kind,
                      metric_par, fpar, ipar, out_values, out_ints)


@kernel(PARALLEL)
def _run_parallel(workers, counter, positions, velocities, gains, tune, switch, term_kind,
                  term_par, term_vec, points, units, arrive, centers, radii, check_kind, check_par,
                  metric_kind, metric_par, fpar, ipar, out_values, out_ints):
    """``workers`` threads take candidates one at a time from ``counter`` (dynamic balance)."""
    batch = positions.shape[0]
    for w in prange(workers):
        while True:
            b = _fetch_add(counter, 0, 1)
            if b >= batch:
                break
            _simulate_one(b, positions, velocities, gains, tune, switch, term_kind, term_par,
                          term_vec, points, units, arrive, centers, radii, check_kind, check_par,
                          metric_kind, metric_par, fpar, ipar, out_values, out_ints)


_PARALLEL_LOCK = threading.Lock()  # numba's workqueue layer must not be entered twice at once


def max_threads() -> int:
    """The most threads the fast path may use: ``NUMBA_NUM_THREADS`` (default: all cores)."""
    return int(numba.config.NUMBA_NUM_THREADS) if numba is not None else 1


def run(model: Model, params: CandidateParams, threads: int | None = None) -> Outcome:
    """Simulate every candidate of ``params`` on ``model`` with the compiled kernels.

    Same contract as :func:`formation.engine.run` without recording: an
    :class:`~formation.engine.Outcome` with the same fields and semantics.

    Parameters
    ----------
    model : Model
    params : CandidateParams
    threads : int, optional
        Worker threads (default: all, :func:`max_threads`). Results do not
        depend on it.

    Raises
    ------
    ValueError
        A component has no kernel (the message names it), or ``threads`` is
        out of range.
    """
    from . import unsupported    # the package's, which knows whether numba is there

    problems = unsupported(model)
    if problems:
        raise ValueError("the fast engine cannot run this model: " + "; ".join(problems)
                         + " (use engine='numpy')")
    limit = max_threads()
    threads = limit if threads is None else int(threads)
    if not 1 <= threads <= limit:
        raise ValueError(f"threads must be between 1 and {limit} (NUMBA_NUM_THREADS), "
                         f"got {threads}")
    packed = pack(model, params)
    batch = packed[0].shape[0]
    out_values = np.empty((batch, 2 + len(model.metrics)))
    out_ints = np.zeros((batch, 3), dtype=np.int64)
    _drive(packed, min(threads, batch), out_values, out_ints)
    return _outcome(model, out_values, out_ints)


def _drive(packed: tuple, workers: int, out_values: np.ndarray, out_ints: np.ndarray) -> None:
    """The serial driver for one worker, else the parallel one on ``workers`` threads."""
    if workers <= 1:
        _run_serial(*packed, out_values, out_ints)
        return
    with _PARALLEL_LOCK:
        previous = numba.get_num_threads()
        numba.set_num_threads(workers)
        try:
            _run_parallel(workers, np.zeros(1, dtype=np.int64), *packed, out_values, out_ints)
        finally:
            numba.set_num_threads(previous)


def _outcome(model: Model, out_values: np.ndarray, out_ints: np.ndarray) -> Outcome:
    """The drivers' output rows as an :class:`~formation.engine.Outcome`."""
    n_metrics = len(model.metrics)
    names = [m.result_name for m in model.all_metrics]
    metrics = {name: out_values[:, k].copy() for k, name in enumerate(names)}
    failure = [None if k < 0 else model.checks[k].reason for k in out_ints[:, O_REASON].tolist()]
    return Outcome(metrics=metrics, settled=out_ints[:, O_SETTLED].astype(bool), failure=failure,
                   steps=out_ints[:, O_STEPS].copy(), partial=out_values[:, 1 + n_metrics].copy(),
                   traces=None)


def warmup() -> float:
    """Compile (or load from numba's cache) both drivers and find numpy's power loop.

    Returns the seconds taken. Optional: the first :func:`run` does the same.
    """
    import time

    if numba is None:
        return 0.0
    start = time.perf_counter()
    power_loop()
    empty_f1, empty_i1 = np.zeros(0), np.zeros(0, dtype=np.int64)
    # two candidates, one agent, no terms, obstacles, checks or metrics, zero steps
    args = (np.zeros((2, 1, 2)), np.zeros((2, 1, 2)), np.zeros((2, 0, 1)), np.zeros((2, 0)),
            np.zeros(2), empty_i1, np.zeros((0, 2)), np.zeros((0, 1, 2)), np.zeros((2, 2)),
            np.zeros((1, 2)), np.zeros(2), np.zeros((0, 2)), empty_f1, empty_i1, empty_f1,
            empty_i1, empty_f1, np.zeros(N_F), np.zeros(N_I, dtype=np.int64))
    out_values, out_ints = np.empty((2, 2)), np.zeros((2, 3), dtype=np.int64)
    _run_serial(*args, out_values, out_ints)
    with _PARALLEL_LOCK:
        _run_parallel(1, np.zeros(1, dtype=np.int64), *args, out_values, out_ints)
    return time.perf_counter() - start
