"""formation-match-copy: a plug-in copy of a built-in term is as exact, and as compiled, as the built-in.

Run after ``pip install ./examples/kernel-plugin`` (the scenario names the
term by its entry point, ``kind: match-copy``).
"""

from __future__ import annotations

import dataclasses
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import formation
import formation.engine.fast
import formation.testing
from formation.kernels import Layout, NoKernel, Packed, TermKernels, resolve
from formation_match_copy import MatchCopy

SCENARIO = Path(__file__).resolve().parents[1] / "scenarios" / "paper.yaml"
BACKENDS = ("compiled", "numpy")


@pytest.fixture(scope="module")
def copied():
    return formation.load_scenario(SCENARIO)


@pytest.fixture(scope="module")
def builtin():
    return formation.load_scenario("paper")


def with_term(scenario, term):
    """``scenario`` with its ``leader_velocity`` term replaced by ``term`` (same id, same gains)."""
    model = scenario.model
    return scenario.with_model(dataclasses.replace(model, terms={**model.terms,
                                                                 "leader_velocity": term}))


def random_designs(scenario, n, seed):
    lower, upper = scenario.design.lower, scenario.design.upper
    return lower + (upper - lower) * np.random.default_rng(seed).random((n, len(lower)))


def assert_bit_identical(ours, theirs):
    """Every result array equal bit for bit (nan where nan, the same sign of zero)."""
    assert sorted(ours.metrics) == sorted(theirs.metrics)
    for name in ours.metrics:
        a, b = np.asarray(ours.metrics[name]), np.asarray(theirs.metrics[name])
        assert a.dtype == b.dtype and a.tobytes() == b.tobytes(), name
    for name in ("feasible", "settled", "steps", "duration", "partial"):
        a, b = np.asarray(getattr(ours, name)), np.asarray(getattr(theirs, name))
        assert a.dtype == b.dtype and a.tobytes() == b.tobytes(), name
    assert ours.failure == theirs.failure


# -- the contract ---------------------------------------------------------------------------

def test_conforms():
    report = formation.testing.check_plugin(MatchCopy)
    assert report.group == "terms"


def test_installed_and_conforms_through_its_entry_point():
    formation.testing.check_registered("terms", "match-copy")


def test_the_compiled_backend_supports_it(copied):
    assert type(copied.model.terms["leader_velocity"]) is MatchCopy
    assert formation.engine.fast.supports(copied.model), formation.engine.fast.unsupported(copied.model)
    layout = Layout(agents=4, dim=2, obstacles=1, dt=0.1)
    spec, packed = resolve(MatchCopy(), TermKernels, layout)
    assert spec.paths() == {"accelerate": "formation_match_copy.kernels:velocity_match"}
    assert isinstance(packed, Packed) and packed.data.size == packed.state == packed.scratch == 0


def test_importing_the_plugin_does_not_import_numba():
    code = "import sys, formation_match_copy; assert 'numba' not in sys.modules, 'numba imported'"
    subprocess.run([sys.executable, "-c", code], check=True)


# -- bit-identical to the built-in ------------------------------------------------------------

@pytest.mark.parametrize("backend", BACKENDS)
def test_reference_designs_bit_identical(copied, builtin, backend):
    designs = [ref["design"] for ref in builtin.references]
    ours = formation.simulate(copied, designs, backend=backend)
    theirs = formation.simulate(builtin, designs, backend=backend)
    assert_bit_identical(ours, theirs)
    assert np.round(ours.settling_time, 1).tolist() == [141.9, 34.0, 34.7]


#: the numpy backend runs a batch of 32 in lockstep: a design that never settles keeps it
#: going for the whole 3 000 s (about a minute); 300 s covers the avoidance and most settling
HORIZON = {"compiled": None, "numpy": 300.0}


@pytest.mark.parametrize("backend", BACKENDS)
def test_random_designs_bit_identical(copied, builtin, backend):
    if HORIZON[backend] is not None:
        copied = copied.with_overrides({"time.horizon": HORIZON[backend]})
        builtin = builtin.with_overrides({"time.horizon": HORIZON[backend]})
    designs = random_designs(builtin, 32, seed=12)
    ours = formation.simulate(copied, designs, backend=backend)
    theirs = formation.simulate(builtin, designs, backend=backend)
    assert_bit_identical(ours, theirs)
    assert ours.feasible.any() and ours.settled.any()      # designs that exercise the run


def test_numpy_method_equals_the_builtin_on_random_contexts():
    builtin_class = type(formation.load_scenario("paper").model.terms["leader_velocity"])
    for dim in (2, 3):
        ctx = formation.testing.make_context(3, dim=dim, obstacles=1, stage="control")
        params = {"gain": np.array([0.0, 0.3, 1.7])}
        ours = MatchCopy().acceleration(ctx, params)
        theirs = builtin_class().acceleration(ctx, params)
        assert ours.tobytes() == theirs.tobytes()
        for a, b in zip(MatchCopy().jacobian(ctx, params), builtin_class().jacobian(ctx, params)):
            assert np.array_equal(a, b)


# -- a subclass that changes the arithmetic loses the kernel -------------------------------------

class Doubled(MatchCopy):
    """Twice the copy's damping: overrides acceleration, declares no kernels of its own."""

    def acceleration(self, ctx, params):
        return 2.0 * super().acceleration(ctx, params)


class Renamed(MatchCopy):
    """Changes nothing the kernel mirrors: keeps the kernel."""


def test_a_subclass_overriding_acceleration_loses_the_kernel(copied):
    with pytest.raises(NoKernel, match="overrides acceleration"):
        resolve(Doubled(), TermKernels, Layout(agents=4, dim=2, obstacles=1, dt=0.1))
    doubled = with_term(copied, Doubled())
    reasons = formation.engine.fast.unsupported(doubled.model)
    assert len(reasons) == 1 and "terms.leader_velocity" in reasons[0], reasons
    with pytest.raises(ValueError, match="overrides acceleration"):
        formation.simulate(doubled, backend="compiled")
    # it still runs, on numpy, with its own arithmetic (not the inherited kernel's)
    short = {"time.horizon": 60.0}
    design = [ref["design"] for ref in copied.references][1]
    ours = formation.simulate(with_term(copied.with_overrides(short), Doubled()), design)
    plain = formation.simulate(copied.with_overrides(short), design)
    assert not np.array_equal(ours.metrics["peak_speed"], plain.metrics["peak_speed"])


def test_a_subclass_that_changes_no_mirrored_method_keeps_the_kernel(copied):
    assert formation.engine.fast.supports(with_term(copied, Renamed()).model)
