"""Parameter declarations: checking, defaults, intervals, and the Component contract."""

from __future__ import annotations

import math

import numpy as np
import pytest

from formation.errors import PluginError
from formation.interfaces import Component, ControllerTerm
from formation.params import REQUIRED, Param, bind_params


def test_declaration_is_validated():
    with pytest.raises(ValueError, match="role"):
        Param("x", "m", "doc", role="knob")
    with pytest.raises(ValueError, match="kind"):
        Param("x", "m", "doc", kind="complex")
    with pytest.raises(ValueError, match="tunable parameters must be floats"):
        Param("x", "m", "doc", kind="int", role="tunable")


def test_required_and_numeric():
    assert Param("x", "m", "doc", REQUIRED).required
    assert not Param("x", "m", "doc", 1.0).required
    assert Param("x", "m", "doc", kind="int").numeric
    assert Param("x", "-", "doc", kind="str").numeric is False
    assert Param("g", "1/s", "doc", role="gain").numeric
    assert repr(REQUIRED) == "REQUIRED"


def test_numbers_are_converted():
    p = Param("x", "m", "doc", lower=0.0)
    assert p.check(3) == 3.0 and isinstance(p.check(3), float)
    q = Param("n", "-", "doc", kind="int")
    assert q.check(4.0) == 4 and isinstance(q.check(4.0), int)
    with pytest.raises(ValueError, match="an integer"):
        q.check(4.5)


@pytest.mark.parametrize("value", [True, "1.0", [1.0], math.nan])
def test_not_a_valid_number(value):
    with pytest.raises(ValueError, match="expected a number"):
        Param("x", "m", "doc").check(value)


def test_infinity_is_never_a_valid_value():
    p = Param("x", "m", "doc", lower=0.0, upper=math.inf)
    for bad in (math.inf, -math.inf):
        with pytest.raises(ValueError, match="finite"):
            p.check(bad)


def test_closed_and_open_intervals():
    closed = Param("x", "m", "doc", lower=0.0, upper=10.0)
    assert closed.check(0.0) == 0.0 and closed.check(10.0) == 10.0
    for bad in (-1e-12, 10.000001):
        with pytest.raises(ValueError, match=r"in \[0, 10\]"):
            closed.check(bad)
    opened = Param("x", "m", "doc", lower=0.0, lower_open=True)
    with pytest.raises(ValueError, match="> 0"):
        opened.check(0.0)
    assert opened.check(1e-300) == 1e-300


@pytest.mark.parametrize("kwargs, text", [
    ({}, ""), ({"lower": 0.0}, ">= 0"), ({"lower": 0.0, "lower_open": True}, "> 0"),
    ({"upper": 5.0}, "<= 5"), ({"lower": 1.0, "upper": 2.0}, "in [1, 2]"),
    ({"lower": 1.0, "upper": 2.0, "lower_open": True}, "in (1, 2]"),
])
def test_interval_words(kwargs, text):
    assert Param("x", "m", "doc", **kwargs).interval() == text


def test_expected_words():
    assert Param("x", "m", "doc", lower=0.0).expected() == "a number >= 0"
    assert Param("x", "m", "doc", optional=True).expected() == "a number or null"
    assert Param("s", "-", "doc", kind="str", choices=("a", "b")).expected() == "one of a, b"
    assert Param("s", "-", "doc", kind="str").expected() == "a string"
    assert Param("b", "-", "doc", kind="bool").expected() == "true or false"
    assert Param("v", "m", "doc", kind="vector").expected() == "a list of numbers"


def test_optional_accepts_null():
    assert Param("x", "m", "doc", optional=True).check(None) is None
    with pytest.raises(ValueError, match="got null"):
        Param("x", "m", "doc").check(None)


def test_strings_and_choices():
    p = Param("mode", "-", "doc", kind="str", choices=("zoh", "rk4"))
    assert p.check("rk4") == "rk4"
    with pytest.raises(ValueError, match="one of zoh, rk4, got 'euler'"):
        p.check("euler")
    with pytest.raises(ValueError):
        Param("s", "-", "doc", kind="str").check(3)


def test_booleans_are_strict():
    p = Param("flag", "-", "doc", kind="bool")
    assert p.check(True) is True
    for bad in (1, "true", None):
        with pytest.raises(ValueError):
            p.check(bad)


def test_vectors():
    v = Param("start", "m", "doc", kind="vector")
    assert v.check([1, 2.5]) == [1.0, 2.5]
    assert v.check((1, 2)) == [1.0, 2.0]
    for bad in ([], "1, 2", [1, "2"], [1, True], [1, math.nan], 3.0):
        with pytest.raises(ValueError):
            v.check(bad)
    vs = Param("points", "m", "doc", kind="vectors")
    assert vs.check([[0, 0], [1, 2]]) == [[0.0, 0.0], [1.0, 2.0]]
    for bad in ([], [1, 2], [[1, 2], []]):
        with pytest.raises(ValueError):
            vs.check(bad)


def test_label():
    assert Param("radius", "m", "doc").label() == "radius [m]"
    assert Param("power", "-", "doc").label() == "power"


# -- bind_params --------------------------------------------------------------

DECLARED = (Param("radius", "m", "doc", REQUIRED, lower=0.0),
            Param("power", "-", "doc", 4.0, lower=0.0),
            Param("measure", "-", "doc", "center", kind="str", choices=("center", "surface")))


def test_bind_fills_defaults_and_converts():
    assert bind_params("Thing", DECLARED, {"radius": 2}) == {"radius": 2.0, "power": 4.0,
                                                            "measure": "center"}


def test_bind_unknown_name_suggests():
    with pytest.raises(PluginError) as caught:
        bind_params("Thing", DECLARED, {"radius": 1.0, "powr": 2.0})
    assert str(caught.value) == "powr: unknown parameter of Thing (did you mean 'power'?)"


def test_bind_missing_required():
    with pytest.raises(PluginError) as caught:
        bind_params("Thing", DECLARED, {})
    assert str(caught.value).startswith("radius: required parameter of Thing is missing")
    assert "a number >= 0" in str(caught.value)


def test_bind_invalid_value_starts_with_the_name():
    with pytest.raises(PluginError) as caught:
        bind_params("Thing", DECLARED, {"radius": -1.0})
    assert str(caught.value) == "radius: expected a number >= 0, got -1.0"


# -- Component ----------------------------------------------------------------

class Spring(ControllerTerm):
    params = (Param("gain", "1/s^2", "stiffness", role="gain", lower=0.0),
              Param("rest", "m", "rest length", 1.5, lower=0.0),
              Param("reach", "m", "tunable reach", 30.0, lower=0.0, role="tunable"))

    def acceleration(self, ctx, params):
        return np.zeros_like(ctx.positions)


class Checked(Component):
    params = (Param("low", "m", "doc", 0.0), Param("high", "m", "doc", 1.0))

    def validate(self):
        if self.low > self.high:
            raise ValueError("high: expected >= low")


def test_component_stores_parameters_and_excludes_gains():
    spring = Spring(rest=2)
    assert spring.rest == 2.0 and spring.reach == 30.0
    assert spring.get_params() == {"rest": 2.0, "reach": 30.0}
    assert [p.name for p in Spring.gain_params()] == ["gain"]
    assert [p.name for p in Spring.tunable_params()] == ["reach"]
    assert Spring(**spring.get_params()).get_params() == spring.get_params()
    assert repr(spring) == "Spring(rest=2.0, reach=30.0)"
    with pytest.raises(PluginError, match="gain: unknown parameter of Spring"):
        Spring(gain=1.0)


def test_display_name_prefers_the_registered_name():
    assert Spring.display_name() == "Spring"
    named = type("Named", (Spring,), {"name": "my-spring"})
    assert named.display_name() == "my-spring"
    with pytest.raises(PluginError, match="unknown parameter of my-spring"):
        named(bogus=1)


def test_validate_runs_after_binding():
    assert Checked(low=0.5).high == 1.0
    with pytest.raises(ValueError, match="high: expected >= low"):
        Checked(low=2.0)


def test_default_state_is_empty():
    assert Spring().init_state(3) == {}


def test_infinity_outside_a_finite_bound_is_refused():
    for bad in (math.inf, -math.inf):
        with pytest.raises(ValueError, match="expected a number"):
            Param("x", "m", "doc", lower=0.0, upper=10.0).check(bad)
