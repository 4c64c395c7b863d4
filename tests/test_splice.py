"""Splicing a generated phase into the step loop (formation.engine.fast.splice): the loop's source
must mean what the phase functions meant, call by call, for every composition."""

import ast
import dataclasses
import math
import re

import numpy as np
import pytest

from formation import bundled_names, load_scenario
from formation.engine.fast import frame, generate
from formation.engine.fast.compose import compose, layout_of
from formation.engine.fast.splice import Phase, splice_calls

CONTEXT = """def _context(t, r):
    lod = 0.0
    for i in range(r.shape[0]):
        lod += r[i] * t + D3[0]   # r and t are the call's, D3 the loop's
    return lod, math.sqrt(lod)
"""

CONTROL = """def _control(mode, acc):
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


def run_calls(r, r_nxt, state, D3):
    """LOOP with the phases called as functions."""
    def _context(t, r):
        lod = 0.0
        for i in range(r.shape[0]):
            lod += r[i] * t + D3[0]
        return lod, math.sqrt(lod)

    def _control(mode, acc):
        for i in range(acc.shape[0]):
            acc[i] = mode + i

    namespace = {"_context": _context, "_control": _control, "math": math}
    exec(LOOP, namespace)
    return namespace["run"](r, r_nxt, state, D3)


def test_parameters_and_locals_of_a_phase():
    context = phases()["_context"]
    assert context.params == ["t", "r"]
    assert context.locals == ["i", "lod"]
    assert context.returns and not phases()["_control"].returns


def test_spliced_loop_computes_what_the_calls_computed():
    D3 = np.array([0.5])
    r, r_nxt = np.array([1.0, 2.0]), np.array([3.0, 4.0])
    expected = run_calls(r, r_nxt, np.zeros((2, 3)), D3)
    text = splice_calls(LOOP, phases())
    assert "_context(" not in text and "_control(" not in text
    namespace = {"math": math}
    exec(text, namespace)
    got = namespace["run"](r, r_nxt, np.zeros((2, 3)), D3)
    assert got[:4] == expected[:4]
    assert np.array_equal(got[4], expected[4])


def test_each_call_site_has_its_own_locals():
    text = splice_calls(LOOP, phases())
    assert "    lod, root = context0_lod, math.sqrt(context0_lod)" in text
    assert "lod_nxt, root_nxt = context1_lod, math.sqrt(context1_lod)" in text
    assert "control2_acc = state[1]" in text          # an expression argument, bound once


@pytest.mark.parametrize("function, message", [
    (["def _bad(x):", "    if x:", "        return 1", "    return 2"], "only a last"),
    (["def _bad(x):", "    y = x", "    return"], "only a last"),
    (["def _bad(x):", "    for i in range(2):", "        if i: return i"], "only a last"),
    (["def _bad(x):", "    x = x * 2", "    return x"], "binds its parameters"),
])
def test_a_phase_that_cannot_be_spliced_is_refused(function, message):
    with pytest.raises(ValueError, match=message):
        Phase(function)


@pytest.mark.parametrize("loop, message", [
    ("def f(u):\n    z = _control(u, u) + 1\n", "followed by"),
    ("def f(u):\n    z = _control(u, u)\n", "returns nothing"),
    ("def f(u):\n    _context(u, u)\n", "returns, but"),
    ("def f(u):\n    z = 1 + _context(u, u)[0]\n", "not whole statements"),
])
def test_a_call_that_cannot_be_spliced_is_refused(loop, message):
    with pytest.raises(ValueError, match=message):
        splice_calls(loop, phases())


def test_a_call_with_the_wrong_arguments_is_refused():
    with pytest.raises(ValueError, match="takes"):
        splice_calls("def f(u):\n    _control(u)\n", phases())


def _bound(tree) -> set[str]:
    return {node.id for node in ast.walk(tree)
            if isinstance(node, ast.Name) and isinstance(node.ctx, ast.Store)}


def compiled_compositions() -> list[str]:
    """The bundled scenarios whose every component has kernels (the filter's among them)."""
    names = [n for n in bundled_names() if not compose(load_scenario(n).model)[1]]
    assert {"paper", "paper-safe", "paper-sensible"} <= set(names)
    return names


@pytest.mark.parametrize("name", compiled_compositions())
@pytest.mark.parametrize("order", ["paper", "standard"])
@pytest.mark.parametrize("dim", [2, 3])
def test_every_generated_loop_binds_only_its_own_names_and_prefixed_locals(name, order, dim):
    model = load_scenario(name).model
    slots, _ = compose(model)
    layout = dataclasses.replace(layout_of(model), dim=dim)
    module = ast.parse(generate.source(slots, order, layout))
    run = next(node for node in module.body if getattr(node, "name", "") == "_run")
    text = ast.unparse(run)
    assert not re.search(r"\b_(context|select|control|propagate|observe)\(", text)
    template = generate._RUN_HEAD + (generate._RUN_PAPER if order == "paper"
                                     else generate._RUN_STANDARD)
    frame_lines = "\n".join(frame.read(bool(generate._flt(slots)), {}))
    filled = template.format(order=order, F_DT=0, I_STEPS=0, REASON=0, frame=frame_lines,
                             views="", flt="", flt0="", flt1="", advance_flt="")
    own = _bound(ast.parse(filled.strip()))
    views = re.compile(r"^[DTSW]\d+$")
    spliced = re.compile(r"^(context|select|control|propagate|observe)\d+_\w+$")
    strays = {n for n in _bound(run) - own if not views.match(n) and not spliced.match(n)}
    assert not strays
