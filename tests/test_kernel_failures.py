"""A third party's kernel that raises: the run fails as on numpy, on any threads.

Raised in the compiled step loop (a C callback) the exception cannot propagate;
before, numba printed it and the candidate's numbers were taken for a finished
run's (formation.engine.fast.raised). Every test runs one composition (compiled once).
"""

import ctypes
import dataclasses
import sys
import threading

import numpy as np
import pytest

import formation
from formation.engine import fast
from formation.errors import PluginFailure
from formation.engine.fast import raised
from raising_kernels import CountOrRaise, GuardOrRaise, MatchOrRaise

pytestmark = pytest.mark.skipif(not fast.available(), reason="numba is not installed")


def model_with(fail: bool):
    scenario = formation.load_scenario("paper", overrides={"time.horizon": 5.0})
    terms = dict(scenario.model.terms)
    terms["leader_velocity"] = MatchOrRaise()
    terms["guard"] = GuardOrRaise()
    model = dataclasses.replace(scenario.model, terms=terms,
                                metrics=[*scenario.model.metrics, CountOrRaise(fail=fail)])
    return scenario, model


def params_for(scenario, references, velocity_gains, guard_gains=None):
    """The fmincon design for every candidate, with these velocity-match and guard gains."""
    designs = np.repeat(references[1:2], len(velocity_gains), axis=0)
    params = scenario.candidate_params(designs)
    modes = params.gains["leader_velocity"]["gain"].shape[1]

    def table(values):
        return np.repeat(np.asarray(values, dtype=float)[:, None], modes, axis=1)

    params.gains["leader_velocity"]["gain"] = table(velocity_gains)
    params.gains["guard"] = {"gain": table(guard_gains or [0.0] * len(velocity_gains))}
    return params


def test_kernels_that_raise_nothing_run_on_both_backends(references):
    scenario, model = model_with(fail=False)
    assert fast.supports(model), fast.unsupported(model)
    params = params_for(scenario, references, [0.5, 0.9])
    compiled = fast.run(model, params, threads=1)
    numpy_run = formation.engine.numpy_engine.run(model, params)
    np.testing.assert_array_equal(compiled.metrics["observed_steps"],
                                  numpy_run.metrics["observed_steps"])
    np.testing.assert_array_equal(compiled.steps, numpy_run.steps)


def failures(model, params, threads):
    """(compiled failure, numpy failure) of one run."""
    with pytest.raises(PluginFailure) as compiled:
        fast.run(model, params, threads=threads)
    with pytest.raises(PluginFailure) as on_numpy:
        formation.engine.numpy_engine.run(model, params)
    return compiled.value, on_numpy.value


@pytest.mark.parametrize("threads", [1, 2])
def test_a_term_kernel_raising_in_the_step_loop_fails_the_run(references, threads, capfd):
    scenario, model = model_with(fail=False)
    compiled, on_numpy = failures(model, params_for(scenario, references, [0.5, 2.0, 0.5, 0.5]),
                                  threads)
    assert compiled.place == "controller.terms.leader_velocity"
    assert compiled.what == "ValueError: gain above 1"
    assert str(compiled) == str(on_numpy)
    assert isinstance(compiled.__cause__, ValueError)    # the numpy method's, for --debug
    assert "Exception ignored" not in capfd.readouterr().err     # raised, not printed


@pytest.mark.parametrize("threads", [1, 2])
def test_a_metric_kernel_raising_in_the_driver_fails_the_run(references, threads):
    scenario, model = model_with(fail=True)
    compiled, on_numpy = failures(model, params_for(scenario, references, [0.5, 0.5, 0.5]),
                                  threads)
    assert compiled.place == f"metrics[{len(model.metrics) - 1}]"
    assert compiled.what == "ArithmeticError: asked to fail"
    assert str(compiled) == str(on_numpy)


def test_a_step_loop_raise_is_named_before_the_metric_that_would_raise_after(references):
    scenario, model = model_with(fail=True)     # the metric raises at the end of every row
    compiled, on_numpy = failures(model, params_for(scenario, references, [2.0, 0.5]), 1)
    assert compiled.place == on_numpy.place == "controller.terms.leader_velocity"


def test_a_row_that_raised_after_its_step_loop_is_the_one_named(references):
    """Row 0's metric raises in the driver; row 1 (whose term would raise) never starts."""
    scenario, model = model_with(fail=True)
    params = params_for(scenario, references, [0.5, 2.0])
    with pytest.raises(PluginFailure) as caught:
        fast.run(model, params, threads=1)
    assert caught.value.place == f"metrics[{len(model.metrics) - 1}]"
    assert isinstance(caught.value.__cause__, ArithmeticError)


def test_a_helper_in_another_module_is_named_by_its_component(references):
    scenario, model = model_with(fail=False)
    params = params_for(scenario, references, [0.5, 0.5], guard_gains=[0.0, 3.0])
    compiled, on_numpy = failures(model, params, 2)
    assert compiled.place == on_numpy.place == "controller.terms.guard"
    assert compiled.what == "ValueError: guard gain above 1"


def test_runs_on_two_python_threads_keep_their_own_errors(references):
    scenario, model = model_with(fail=False)
    jobs = {"controller.terms.leader_velocity": params_for(scenario, references, [2.0, 0.5]),
            "controller.terms.guard": params_for(scenario, references, [0.5, 0.5],
                                                 guard_gains=[0.0, 3.0])}
    seen = {place: [] for place in jobs}

    def keep_failing(place):
        for _ in range(6):
            try:
                fast.run(model, jobs[place], threads=1)
            except PluginFailure as failure:
                seen[place].append((failure.place, str(failure.__cause__)))

    threads = [threading.Thread(target=keep_failing, args=(place,)) for place in jobs]
    for thread in threads:
        thread.start()
    for thread in threads:
        thread.join()
    assert seen["controller.terms.leader_velocity"] == [
        ("controller.terms.leader_velocity", "gain above 1")] * 6
    assert seen["controller.terms.guard"] == [("controller.terms.guard", "guard gain above 1")] * 6


def test_a_foreign_callback_report_still_reaches_the_hook_before():
    """A numba callback of the user's, raising on a thread that is not a run's, is theirs."""
    from numba import cfunc, types

    @cfunc(types.int64(types.int64))
    def foreign(x):
        if x > 0:
            raise KeyError("the user's own")
        return x

    call = ctypes.CFUNCTYPE(ctypes.c_int64, ctypes.c_int64)(foreign.address)
    theirs = []
    before = sys.unraisablehook
    sys.unraisablehook = theirs.append
    try:
        with raised.CallbackErrors() as run:
            worker = threading.Thread(target=call, args=(1,))
            worker.start()
            worker.join()
            assert sys.unraisablehook is not theirs.append     # the run's hook, meanwhile
        assert sys.unraisablehook == theirs.append              # restored after
        assert [type(u.exc_value) for u in theirs] == [KeyError] and run.errors == []
        with raised.CallbackErrors():
            sys.unraisablehook = mine = (lambda unraisable: None)     # set during a run
        assert sys.unraisablehook is mine                       # and kept
    finally:
        sys.unraisablehook = before
