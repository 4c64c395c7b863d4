"""A third party's kernel that raises: the run fails naming the component, on any threads.

Raised in the compiled step loop (a C callback) the exception cannot propagate;
before, numba printed it and the candidate's numbers were taken for a finished
run's (formation.fast.raised).
"""

import dataclasses

import numpy as np
import pytest

import formation
from formation import fast
from formation.errors import PluginFailure
from raising_kernels import CountOrRaise, MatchOrRaise


def model_with(fail: bool):
    scenario = formation.load_scenario("paper", overrides={"time.horizon": 5.0})
    terms = dict(scenario.model.terms)
    terms["leader_velocity"] = MatchOrRaise()
    model = dataclasses.replace(scenario.model, terms=terms,
                                metrics=[*scenario.model.metrics, CountOrRaise(fail=fail)])
    return scenario, model


def params_for(scenario, references, velocity_gains):
    designs = np.repeat(references[:1], len(velocity_gains), axis=0)
    params = scenario.candidate_params(designs)
    params.gains["leader_velocity"]["gain"] = np.repeat(
        np.asarray(velocity_gains, dtype=float)[:, None],
        params.gains["leader_velocity"]["gain"].shape[1], axis=1)
    return params


def test_kernels_that_raise_nothing_run_on_both_backends(references):
    scenario, model = model_with(fail=False)
    assert fast.supports(model), fast.unsupported(model)
    params = params_for(scenario, references, [0.5, 0.9])
    compiled = fast.run(model, params, threads=1)
    numpy_run = formation.engine.run(model, params)
    np.testing.assert_array_equal(compiled.metrics["observed_steps"],
                                  numpy_run.metrics["observed_steps"])


@pytest.mark.parametrize("threads", [1, 2])
def test_a_term_kernel_raising_in_the_step_loop_fails_the_run(references, threads, capfd):
    scenario, model = model_with(fail=False)
    params = params_for(scenario, references, [0.5, 2.0, 0.5, 0.5])
    with pytest.raises(PluginFailure) as raised:
        fast.run(model, params, threads=threads)
    failure = raised.value
    assert failure.place == "controller.terms.leader_velocity"
    assert failure.what == "ValueError: gain above 1"
    assert isinstance(failure.__cause__, ValueError)
    assert "Exception ignored" not in capfd.readouterr().err     # raised, not printed
    with pytest.raises(PluginFailure) as on_numpy:                # as the numpy path says it
        formation.engine.run(model, params)
    assert (on_numpy.value.place, on_numpy.value.what) == (failure.place, failure.what)


@pytest.mark.parametrize("threads", [1, 2])
def test_a_metric_kernel_raising_in_the_driver_fails_the_run(references, threads):
    scenario, model = model_with(fail=True)
    params = params_for(scenario, references, [0.5, 0.5, 0.5])
    with pytest.raises(PluginFailure) as raised:
        fast.run(model, params, threads=threads)
    assert raised.value.place == f"metrics[{len(model.metrics) - 1}]"
    assert raised.value.what == "ArithmeticError: asked to fail"
