"""Drivers: a model's batch through its generated loop, serially or on threads.

Candidates are simulated independently, each from its first step to its
own stop (no compaction needed). One compiled driver, ``run_batch``, takes
candidates from an atomic counter; it releases the GIL, so ``threads``
Python threads run it at once on the same batch (load balancing for runs of
very different lengths), and one serves a serial run too: a composition
compiles one driver, not a serial and a parallel one. Which thread runs a
candidate never changes its numbers, so results are bit-identical for any
thread count.
"""

from __future__ import annotations

import threading

import numpy as np

from formation import notices
from formation.engine.numpy_engine import CandidateParams, Model, Outcome
from formation.errors import PluginFailure
from formation.kernels.jit import numba
from formation.kernels.npmath import compile_cached, power_loop
from formation.engine.fast import aside, frame, generate, loopfile, raised
from formation.engine.fast.arrange import arrange
from formation.engine.fast.atomics import scalar_loops
from formation.engine.fast.compile_note import will_compile
from formation.engine.fast.compose import compose, gains_table, initial_states, layout_of, tune_table



def max_threads() -> int:
    """The most threads the fast path may use: ``NUMBA_NUM_THREADS`` (default: all cores)."""
    return int(numba.config.NUMBA_NUM_THREADS) if numba is not None else 1


def loop_for(model: Model):
    """The generated loop module of ``model``'s composition, and its slots.

    Raises
    ------
    ValueError
        A component has no kernel (the message names it).
    """
    slots, problems = compose(model)
    if problems:
        raise ValueError("the fast engine cannot run this model: " + "; ".join(problems)
                         + " (use backend=\"numpy\")")
    layout = layout_of(model)
    return loopfile.loop_module(slots, model.order, layout), arrange(slots, layout).slots


def arguments(model: Model, slots, params: CandidateParams) -> tuple:
    """The generated drivers' arguments for ``params`` (outputs excluded); ``slots`` as
    :func:`loop_for` gives them (in the columns' order of :mod:`formation.engine.fast.arrange`)."""
    positions, velocities = initial_states(model, params.batch)
    arrangement = arrange(slots, layout_of(model))
    slots = arrangement.slots
    groups = arrangement.table()
    fpar = np.zeros(generate.N_F)
    ipar = np.zeros(generate.N_I + len(groups), dtype=np.int64)
    ipar[generate.N_I:] = groups
    ipar[generate.I_OBSTACLES] = len(model.obstacles)
    fpar[generate.F_DT] = float(model.dt)
    ipar[generate.I_STEPS] = int(model.steps)
    cap = getattr(model, "settling_cap", None)
    ipar[generate.I_HAS_CAP] = int(cap is not None)
    fpar[generate.F_CAP] = 0.0 if cap is None else float(cap)
    ipar[generate.I_POW_LOOP] = power_loop()
    tunes = [tune_table(slot, params) for slot in slots]
    counts = [[len(s.packed.data) for s in slots], [t.shape[1] for t in tunes],
              [s.packed.state for s in slots], [s.packed.scratch for s in slots]]
    offs = np.zeros((4, len(slots) + 1), dtype=np.int64)
    offs[:, 1:] = np.cumsum(np.array(counts, dtype=np.int64).reshape(4, len(slots)), axis=1)
    data = np.ascontiguousarray(np.concatenate([s.packed.data for s in slots]), dtype=np.float64)
    tune = np.ascontiguousarray(np.concatenate(tunes, axis=1), dtype=np.float64)
    # the step loop views what the frame points to as C-contiguous (formation.engine.fast.frame)
    gains = np.ascontiguousarray(gains_table(model, slots, params), dtype=np.float64)
    return positions, velocities, gains, fpar, ipar, offs, data, tune


def fits(shape: tuple, given: tuple) -> bool:
    """Whether initial states of shape ``given`` (agents, dimension) fit a loop's ``SHAPE``
    (``None`` where the loop reads the size at run time)."""
    return len(shape) == len(given) and all(s is None or s == g for s, g in zip(shape, given))


def run(model: Model, params: CandidateParams, threads: int | None = None) -> Outcome:
    """Simulate every candidate of ``params`` on ``model`` with the compiled kernels.

    Same contract as :func:`formation.engine.numpy_engine.run` without recording: an
    :class:`~formation.engine.numpy_engine.Outcome` with the same fields and semantics.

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
    PluginFailure
        A kernel raised (the component named as the numpy backend names it).
    """
    if numba is None:
        raise ValueError("the fast engine cannot run this model: numba is not installed "
                         "(use backend=\"numpy\")")
    limit = max_threads()
    threads = limit if threads is None else int(threads)
    if not 1 <= threads <= limit:
        raise ValueError(f"threads must be between 1 and {limit} (NUMBA_NUM_THREADS), "
                         f"got {threads}")
    module, slots = loop_for(model)
    args = arguments(model, slots, params)
    if not fits(module.SHAPE, args[0].shape[1:]):   # the loop views arrays by literal shapes
        raise ValueError(f"the loop for {module.SHAPE} (agents, dimension) was given "
                         f"initial states of shape {args[0].shape[1:]}")
    batch = params.batch
    out_values = np.empty((batch, 2 + len(model.metrics)))
    out_ints = np.zeros((batch, 3), dtype=np.int64)
    workers = min(threads, batch)
    if not module.run_batch.signatures:
        _first_call(module, args, out_values, out_ints)
    args[4][generate.I_STEP_LOOP] = module.step_address()
    out_ints[:, generate.O_REASON] = frame.UNFINISHED     # until a row's run ends
    driver_error = None
    with raised.CallbackErrors() as reported:
        try:
            _drive(module, args, workers, out_values, out_ints, reported)
        except Exception as exc:        # a kernel raised in the driver (or numba did)
            driver_error = exc
    unfinished = np.flatnonzero(out_ints[:, generate.O_REASON] == frame.UNFINISHED)
    if driver_error is not None or unfinished.size:
        _raise_failure(model, params, slots, unfinished, reported.errors, driver_error)
    return _outcome(model, out_values, out_ints)


def _raise_failure(model, params, slots, unfinished, reported: list, driver_error) -> None:
    """Raise what a run in which a kernel (or the driver) raised raises (:func:`_failure`)."""
    error = reported[0] if reported else driver_error
    failure, from_numpy = _failure(model, params, slots, unfinished, error,
                                   error is not driver_error)
    if driver_error is not None and driver_error is not error:
        failure.add_note(f"the driver raised too: {raised.describe(driver_error)}")
    if failure is error:
        raise error
    if from_numpy:         # caused by the plug-in's numpy method (a Python traceback to read)
        raise failure
    raise failure from error


def _failure(model: Model, params: CandidateParams, slots, unfinished, error,
             in_step_loop: bool) -> tuple[BaseException, bool]:
    """What a run in which ``error`` was raised (in the step loop, or in the driver) raises,
    and whether it is the numpy backend's.

    The numpy backend's :class:`~formation.errors.PluginFailure` for the
    first unfinished candidate (the lowest row a thread started: rows are
    taken in order and a row is marked finished only after its last
    kernel, so it is one that failed), which names the component exactly;
    failing that, the component whose kernel is the raise site; failing
    that, a driver's exception as it is (not a kernel's), or, from the step
    loop, a failure naming the raise site.
    """
    from formation.engine.numpy_engine import run as run_numpy

    if unfinished.size:
        row = int(unfinished[0])
        try:
            run_numpy(_one_start(model, row), params.subset(np.array([row])))
        except PluginFailure as numpy_failure:
            return numpy_failure, True
        except Exception:               # numpy fails otherwise: the raise site names it
            pass
    named = raised.failure(slots, error)
    if named is not None:
        return named, False
    if error is not None and not in_step_loop:
        return error, False              # not a kernel's: the driver's own
    return raised.unplaced(error), False


def _first_call(module, args: tuple, out_values, out_ints) -> None:
    """Compile ``module``'s driver and step loop or load them from numba's cache, one process
    at a time; on a first compile the step loop compiles in a second process meanwhile
    (:mod:`formation.engine.fast.aside`)."""
    counter = np.zeros(1, dtype=np.int64)
    signature = tuple(numba.typeof(a) for a in (counter, *args, out_values, out_ints))
    with loopfile.locked(module.LOCK), scalar_loops():
        helper = aside.start(module) if will_compile([module.run_batch]) else None
        try:
            if helper is not None:
                compile_cached()        # what the step loop calls, for the helper to load
            module.run_batch.compile(signature)
        finally:
            helped = aside.finish(helper)
        if helper is not None and not helped:
            notices.compile_notice("the second process did not compile the step loop; "
                                   "compiling it here ...")
        module.step_address()


def _drive(module, args: tuple, workers: int, out_values, out_ints,
           reported: raised.CallbackErrors) -> None:
    """``module.run_batch`` on ``workers`` threads (this one alone for one worker).

    Each worker thread joins ``reported`` (numba's reports from the step
    loop). An exception in any thread is raised here, once every thread has
    stopped (the others' as notes on it).
    """
    counter = np.zeros(1, dtype=np.int64)
    if workers <= 1:
        module.run_batch(counter, *args, out_values, out_ints)
        return
    batch = out_ints.shape[0]
    errors = []

    def work():
        reported.adopt()
        try:
            module.run_batch(counter, *args, out_values, out_ints)
        except BaseException as exc:    # carried to the caller's thread
            counter[0] = batch          # the other threads start no further row
            errors.append(exc)
        finally:
            reported.leave()

    threads = [threading.Thread(target=work) for _ in range(workers - 1)]
    for thread in threads:
        thread.start()
    try:
        module.run_batch(counter, *args, out_values, out_ints)
    except BaseException as exc:        # an interrupt too: stop the workers soon
        counter[0] = batch
        errors.insert(0, exc)
    finally:
        for thread in threads:
            thread.join()
    if errors:
        for other in errors[1:]:
            errors[0].add_note(f"another thread raised too: {raised.describe(other)}")
        raise errors[0]


def _outcome(model: Model, out_values: np.ndarray, out_ints: np.ndarray) -> Outcome:
    """The drivers' output rows as an :class:`~formation.engine.numpy_engine.Outcome`."""
    n_metrics = len(model.metrics)
    names = [m.result_name for m in model.all_metrics]
    metrics = {name: out_values[:, k].copy() for k, name in enumerate(names)}
    failure = [None if k < 0 else model.checks[k].reason
               for k in out_ints[:, generate.O_REASON].tolist()]
    return Outcome(metrics=metrics, settled=out_ints[:, generate.O_SETTLED].astype(bool),
                   failure=failure, steps=out_ints[:, generate.O_STEPS].copy(),
                   partial=out_values[:, 1 + n_metrics].copy(), traces=None)


def warmup(model: Model | None = None) -> float:
    """Find numpy's power loop and compile (or load from the cache) ``model``'s driver.

    Without a model only the power loop is found (loops are per composition).
    The driver serves any number of threads. Returns the seconds taken.
    Optional: the first :func:`run` does the same.
    """
    import time

    if numba is None:
        return 0.0
    start = time.perf_counter()
    power_loop()
    if model is not None:
        model = _one_start(model)
        module, slots = loop_for(model)
        params = _probe_params(model, slots)
        args = arguments(model, slots, params)
        out_values = np.empty((2, 2 + len(model.metrics)))
        out_ints = np.zeros((2, 3), dtype=np.int64)
        _first_call(module, args, out_values, out_ints)
    return time.perf_counter() - start


def _one_start(model: Model, row: int = 0) -> Model:
    """``model`` with one initial state (A, D) for every candidate: candidate ``row``'s, if it
    holds one per candidate."""
    import dataclasses

    def pick(values):
        values = np.asarray(values)
        return values[row] if values.ndim == 3 else values

    return dataclasses.replace(model, initial_positions=pick(model.initial_positions),
                               initial_velocities=pick(model.initial_velocities))


def _probe_params(model: Model, slots) -> CandidateParams:
    """Two candidates with every gain zero (enough to compile the drivers' signatures)."""
    n_modes = len(model.schedule.modes)
    gains = {s.label.split(".", 1)[1]: {name: np.zeros((2, n_modes)) for name in s.gains}
             for s in slots if s.role == "term"}
    params = CandidateParams(components={}, gains=gains)
    if not gains:
        params.components["probe"] = {"x": np.zeros(2)}
    return params


# -- what a call compiles (read by compile_note's notice) -----------------------

def run_drivers(model, params, threads=None, *args, **kwargs) -> list:
    """The generated driver :func:`formation.engine.fast.run` will call for these arguments."""
    module, _ = loop_for(model)
    return [module.run_batch]


def warm_drivers(model=None, *args, **kwargs) -> list:
    """The drivers :func:`formation.engine.fast.warmup` compiles for ``model`` (none without one)."""
    if model is None:
        return []
    module, _ = loop_for(_one_start(model))
    return [module.run_batch]
