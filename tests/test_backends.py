"""Backends as objects: numpy and compiled behind one protocol, chosen outside the engine."""

from __future__ import annotations

import numpy as np
import pytest

import formation
from formation.engine.backends import CompiledBackend, NumpyBackend, choose
from formation.execution.executors import InProcess
from formation.plugins.olfati_saber import OlfatiSaberAlpha

FMINCON = [24.0777, 0.0021, 66.2946, 16.8299, 22.0434, 50.8013]


def test_both_backends_give_the_same_numbers():
    scenario = formation.load_scenario("paper")
    params = scenario.candidate_params(scenario.design.as_batch([FMINCON, scenario.design.initial]))
    slow = NumpyBackend().run(scenario.model, params)
    fast = CompiledBackend(threads=1).run(scenario.model, params)
    for name in slow.metrics:
        np.testing.assert_array_equal(fast.metrics[name], slow.metrics[name])   # bit for bit
    assert fast.failure == slow.failure
    assert fast.metrics["settling_time"][0] == pytest.approx(34.0)


def test_choose_prefers_compiled_and_honours_names_and_the_environment(monkeypatch):
    model = formation.load_scenario("paper").model
    monkeypatch.delenv("FORMATION_ENGINE", raising=False)
    assert isinstance(choose(model), CompiledBackend)
    assert isinstance(choose(model, "numpy"), NumpyBackend)
    assert isinstance(choose(model, "fast"), CompiledBackend)        # the older name
    monkeypatch.setenv("FORMATION_ENGINE", "numpy")
    assert isinstance(choose(model), NumpyBackend)
    assert isinstance(choose(model, "compiled"), CompiledBackend)    # a name beats the variable
    with pytest.raises(ValueError, match="expected one of auto, numpy, compiled"):
        choose(model, "cuda")


def test_auto_runs_a_small_batch_on_numpy_until_the_driver_is_compiled(monkeypatch):
    from formation.engine import backends
    from formation.engine import fast

    model = formation.load_scenario("paper").model
    monkeypatch.delenv("FORMATION_ENGINE", raising=False)
    monkeypatch.setattr(fast, "ready", lambda m: False)       # as in a fresh environment
    assert isinstance(choose(model, batch=1), NumpyBackend)
    assert isinstance(choose(model, batch=backends.SMALL_BATCH), NumpyBackend)
    assert isinstance(choose(model, batch=backends.SMALL_BATCH + 1), CompiledBackend)
    assert isinstance(choose(model), CompiledBackend)              # no batch given: compiled
    assert isinstance(choose(model, "compiled", batch=1), CompiledBackend)   # a name decides



def test_auto_compiles_for_a_small_batch_among_many_obstacles(monkeypatch):
    # numpy measures obstacles one by one in Python: with many, a first compile is quicker
    from formation.engine import backends
    from formation.engine import fast

    many = ", ".join(f"{{kind: circle, center: [{400.0 + 10 * k}, 0.0], radius: 1.0}}"
                     for k in range(backends.SMALL_LAYOUT_OBSTACLES + 1))
    model = formation.load_scenario("paper", overrides=[f"obstacles=[{many}]"]).model
    monkeypatch.delenv("FORMATION_ENGINE", raising=False)
    monkeypatch.setattr(fast, "ready", lambda m: False)       # as in a fresh environment
    assert isinstance(choose(model, batch=1), CompiledBackend)
    assert isinstance(choose(model, "numpy", batch=1), NumpyBackend)
    monkeypatch.setattr(fast, "ready", lambda m: True)
    assert isinstance(choose(model, batch=1), CompiledBackend)


def test_only_a_one_off_simulation_skips_the_compile(monkeypatch):
    from formation.engine import fast

    scenario = formation.load_scenario("paper")
    monkeypatch.delenv("FORMATION_ENGINE", raising=False)
    monkeypatch.setattr(fast, "ready", lambda m: False)
    used = []
    for cls in (NumpyBackend, CompiledBackend):
        original = cls.run
        monkeypatch.setattr(cls, "run", lambda self, *a, _o=original, **k: used.append(self.name)
                            or _o(self, *a, **k))
    one_off = formation.simulate(scenario, FMINCON, one_off=True)
    repeated = formation.simulate(scenario, FMINCON)        # an optimiser's call: compiled
    assert used == ["numpy", "compiled"]
    assert one_off.settling_time[0] == repeated.settling_time[0] == pytest.approx(34.0)


def test_a_compiled_driver_is_ready():
    from formation.engine import fast

    scenario = formation.load_scenario("paper")
    fast.warmup(scenario.model)
    assert fast.ready(scenario.model)
    assert not fast.ready(_numpy_only_model())   # a term without kernels


class NumpyOnlyAlpha(OlfatiSaberAlpha):
    """A third party's copy of the α term that gives no kernels (it runs on numpy)."""

    kernels = None


def _numpy_only_model():
    """``olfati-vs-paper`` with its lattice term replaced by :class:`NumpyOnlyAlpha`."""
    import copy
    import dataclasses

    model = formation.load_scenario("olfati-vs-paper").model
    terms = dict(model.terms)
    terms["lattice"] = copy.copy(terms["lattice"])
    terms["lattice"].__class__ = NumpyOnlyAlpha
    return dataclasses.replace(model, terms=terms)


def test_a_model_without_kernels_falls_back_or_is_refused_by_name():
    model = _numpy_only_model()
    assert CompiledBackend().unsupported(model)
    assert isinstance(choose(model), NumpyBackend)
    with pytest.raises(ValueError, match="NumpyOnlyAlpha has no kernels"):
        choose(model, "compiled")


def test_the_backend_travels_with_the_job_to_any_executor():
    scenario = formation.load_scenario("paper")
    compiled = formation.simulate(scenario, FMINCON, executor=InProcess(), backend="compiled")
    numpy = formation.simulate(scenario, FMINCON, executor=InProcess(), backend="numpy")
    assert compiled.settling_time[0] == numpy.settling_time[0] == pytest.approx(34.0)
