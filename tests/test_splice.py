"""Splicing a generated phase into the step loop (formation.fast.splice): the loop's source
must mean what the phase functions meant, call by call."""

import math

import pytest

from formation.fast.splice import Phase, splice_calls

CONTEXT = """@phase
def _context(t, r, views):
    D3 = views[3]
    lod = 0.0
    for i in range(r.shape[0]):
        lod += r[i] * t + D3[0]   # r and t are the call's
    return lod, math.sqrt(lod)
"""

CONTROL = """@phase
def _control(mode, acc, views):
    for i in range(acc.shape[0]):
        acc[i] = mode + i
"""

LOOP = """def run(r, r_nxt, state, D3):
    t = 2.0
    lod, root = _context(t, r)
    for step in range(2):
        lod_nxt, root_nxt = _context(
            t + step, r_nxt)
        _control(step, state[1])
    return lod, root, lod_nxt, root_nxt, state
"""


def phases():
    return {p.name: p for p in (Phase(CONTEXT.splitlines()), Phase(CONTROL.splitlines()))}


def test_parameters_locals_and_views_of_a_phase():
    context = phases()["_context"]
    assert context.params == ["t", "r", "views"]
    assert context.locals == ["i", "lod"]
    assert context.views() == {"D3"}
    assert not any("views[" in line for line in context.body)


def test_spliced_loop_computes_what_the_calls_computed():
    import numpy as np

    def _context(t, r):
        lod = 0.0
        for i in range(r.shape[0]):
            lod += r[i] * t + D3[0]
        return lod, math.sqrt(lod)

    def _control(mode, acc):
        for i in range(acc.shape[0]):
            acc[i] = mode + i

    D3 = np.array([0.5])
    r, r_nxt = np.array([1.0, 2.0]), np.array([3.0, 4.0])
    called = {"_context": _context, "_control": _control, "math": math}
    exec(LOOP, called)
    expected = called["run"](r, r_nxt, np.zeros((2, 3)), D3)

    text = splice_calls(LOOP, phases())
    assert "_context(" not in text and "_control(" not in text
    spliced = {"math": math}
    exec(text, spliced)
    got = spliced["run"](r, r_nxt, np.zeros((2, 3)), D3)
    for a, b in zip(got[:4], expected[:4]):
        assert a == b
    assert np.array_equal(got[4], expected[4])


def test_each_call_site_has_its_own_locals():
    text = splice_calls(LOOP, phases())
    prefixes = {line.split("_lod")[0].strip() for line in text.splitlines()
                if "_lod =" in line and "lod_nxt" not in line}
    assert len(prefixes) == 2                       # two sites of _context
    assert "    lod, root = c0_lod, math.sqrt(c0_lod)" in text
    assert "c2_acc = state[1]" in text             # an expression argument, bound once


def test_a_return_that_is_not_last_is_refused():
    phase = Phase(["def _bad(x):", "    if x:", "        return 1", "    return 2"])
    with pytest.raises(ValueError, match="only a last, unconditional return"):
        phase.spliced(["y"], "z", "b0_", "    ")


def test_a_call_with_the_wrong_arguments_is_refused():
    with pytest.raises(ValueError, match="takes"):
        phases()["_control"].spliced(["step"], None, "c0_", "    ")
