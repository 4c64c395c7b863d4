"""The strict YAML loader: YAML 1.2 scalars, no duplicate keys, line marks."""

from __future__ import annotations

import math

import pytest

from formation.errors import ScenarioError
from formation.yamlio import LocatedDict, LocatedList, load_text, load_value


@pytest.mark.parametrize("text, value", [
    ("1e-3", 0.001), ("1E3", 1000.0), (".5", 0.5), ("-2.5e+2", -250.0), ("3.", 3.0),
    ("1_000.5", 1000.5), (".inf", math.inf), ("-.inf", -math.inf), ("+.inf", math.inf),
])
def test_yaml12_floats(text, value):
    loaded = load_text(f"x: {text}\n")["x"]
    assert isinstance(loaded, float)
    assert loaded == value


def test_nan_loads_as_nan():
    assert math.isnan(load_text("x: .nan\n")["x"])


@pytest.mark.parametrize("text, value", [("7", 7), ("-3", -3), ("0", 0), ("1_000", 1000)])
def test_integers_stay_integers(text, value):
    loaded = load_text(f"x: {text}\n")["x"]
    assert type(loaded) is int and loaded == value


@pytest.mark.parametrize("text", ["true", "True", "TRUE", "false", "False"])
def test_only_true_false_are_booleans(text):
    assert isinstance(load_text(f"x: {text}\n")["x"], bool)


@pytest.mark.parametrize("text", ["yes", "no", "on", "off", "y", "n"])
def test_yaml11_booleans_stay_strings(text):
    assert load_text(f"x: {text}\n")["x"] == text


def test_null_and_strings():
    loaded = load_text("a: null\nb: ~\nc: zoh\nd: '1e-3'\n")
    assert loaded == {"a": None, "b": None, "c": "zoh", "d": "1e-3"}


def test_lines_are_recorded():
    loaded = load_text("a: 1\nb:\n  c: [1, 2]\n  d:\n    - x\n    - y\n")
    assert isinstance(loaded, LocatedDict)
    assert loaded.where("a") == 1 and loaded.where("b") == 2
    inner = loaded["b"]
    assert isinstance(inner, LocatedDict) and inner.where("c") == 3 and inner.where("d") == 4
    items = inner["d"]
    assert isinstance(items, LocatedList) and items.lines == [5, 6]
    assert items.where(1) == 6
    # an unknown key or index falls back to the container's own line
    assert inner.where("missing") == inner.line == 3
    assert items.where(9) == items.line


def test_loaded_values_behave_as_plain_containers():
    loaded = load_text("a: [1, 2]\nb: {c: 3}\n")
    assert loaded == {"a": [1, 2], "b": {"c": 3}}
    assert isinstance(loaded, dict) and isinstance(loaded["a"], list)


@pytest.mark.parametrize("text, line, path", [
    ("a: 1\na: 2\n", 2, "a"),
    ("a:\n  b: 1\n  b: 2\n", 3, "a.b"),
    ("a:\n  - {x: 1}\n  - {x: 1, y: 2, x: 3}\n", 3, "a[1].x"),
    ("top: [1, {q: 1, q: 2}]\n", 1, "top[1].q"),
])
def test_duplicate_keys_name_both_lines_and_the_path(text, line, path):
    with pytest.raises(ScenarioError) as caught:
        load_text(text, "dup.yaml")
    error = caught.value
    assert (error.source, error.line, error.path) == ("dup.yaml", line, path)
    assert "duplicate key" in str(error) and "first given on line" in str(error)


def test_duplicate_key_after_a_failed_load_has_a_fresh_path():
    with pytest.raises(ScenarioError):
        load_text("a:\n  b: [1, {c: 1, c: 2}]\n")
    with pytest.raises(ScenarioError) as caught:
        load_text("x: 1\nx: 2\n")
    assert caught.value.path == "x"


@pytest.mark.parametrize("text, line", [
    ("a: 1\nb: x: y\n", 2),
    ("a: 1\n b: 2\n", 2),
    ("a: [1, 2\nc: 3\n", 2),
])
def test_syntax_errors_give_a_line(text, line):
    with pytest.raises(ScenarioError) as caught:
        load_text(text, "broken.yaml")
    assert caught.value.line == line
    assert str(caught.value).startswith(f"broken.yaml:{line}: YAML syntax error")


def test_unhashable_key_is_an_error():
    with pytest.raises(ScenarioError, match="mapping keys must be plain scalars"):
        load_text("? [1, 2]\n: x\n")


def test_python_tags_are_refused():
    with pytest.raises(ScenarioError):
        load_text("x: !!python/object/apply:os.system ['true']\n")


def test_anchors_and_merge_keys():
    loaded = load_text("base: &b {dt: 0.1}\nother:\n  <<: *b\n  horizon: 3\n")
    assert loaded["other"] == {"dt": 0.1, "horizon": 3}


def test_load_value_for_overrides():
    assert load_value("0.2", "--set x") == 0.2
    assert load_value("[1, 2]", "--set x") == [1, 2]
    assert load_value("null", "--set x") is None
    assert load_value("zoh", "--set x") == "zoh"
    assert load_value("", "--set x") == ""
    assert load_value("1e-3", "--set x") == 0.001
    with pytest.raises(ScenarioError) as caught:
        load_value("[1", "--set x")
    assert caught.value.source == "--set x"


def test_empty_document_is_none():
    assert load_text("") is None
