"""Copying, freezing, slicing and comparing nested arguments and results.

A component's arguments are arrays, or dicts and tuples of arrays (the
``params`` mapping); these helpers treat all of them alike.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np


def copy(value):
    """A copy of an array; anything else as it is."""
    return value.copy() if isinstance(value, np.ndarray) else value


def frozen(array: np.ndarray) -> np.ndarray:
    """A read-only copy: writing into it raises ``ValueError: ... read-only``."""
    array = array.copy()
    array.setflags(write=False)
    return array


def copy_tree(value):
    """A deep copy of every array in nested dicts, lists and tuples."""
    if isinstance(value, np.ndarray):
        return value.copy()
    if isinstance(value, dict):
        return {k: copy_tree(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return type(value)(copy_tree(v) for v in value)
    return value


def freeze_tree(value):
    """Make every array in ``value`` read-only, in place; returns ``value``."""
    if isinstance(value, np.ndarray):
        value.setflags(write=False)
    elif isinstance(value, dict):
        for v in value.values():
            freeze_tree(v)
    elif isinstance(value, (list, tuple)):
        for v in value:
            freeze_tree(v)
    return value


def slice_tree(value, b: int):
    """Candidate ``b`` alone (a batch of one) of every array in ``value``."""
    if isinstance(value, np.ndarray):
        return value[b:b + 1].copy()
    if isinstance(value, dict):
        return {k: slice_tree(v, b) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return type(value)(slice_tree(v, b) for v in value)
    return value


def walk_pairs(before, after, path="params"):
    """``(label, before, after)`` for every array of a nested argument (a tuple of arguments)."""
    if isinstance(before, tuple) and path == "params":
        for x, y in zip(before, after):
            yield from walk_pairs(x, y, "params")
    elif isinstance(before, np.ndarray):
        yield path, before, after
    elif isinstance(before, dict):
        for k in before:
            yield from walk_pairs(before[k], after[k], f"{path}[{k!r}]")
    elif isinstance(before, (list, tuple)):
        for i, (x, y) in enumerate(zip(before, after)):
            yield from walk_pairs(x, y, f"{path}[{i}]")


def pairs(a, b):
    """Matching outputs of two calls, labelled, as ``(a_i, b_i, label)``."""
    if isinstance(a, tuple):
        return [(np.asarray(x), np.asarray(y), f"output {i}") for i, (x, y) in enumerate(zip(a, b))]
    return [(np.asarray(a), np.asarray(b), "output")]


def yaml_equal(a: Any, b: Any) -> bool:
    """Equal as YAML values: ints and floats compare by value, ``nan`` equals ``nan``."""
    if isinstance(a, float) and isinstance(b, float) and math.isnan(a) and math.isnan(b):
        return True
    if isinstance(a, dict) and isinstance(b, dict):
        return a.keys() == b.keys() and all(yaml_equal(a[k], b[k]) for k in a)
    if isinstance(a, (list, tuple)) and isinstance(b, (list, tuple)):
        return len(a) == len(b) and all(yaml_equal(x, y) for x, y in zip(a, b))
    if type(a) is type(b) and a == b:
        return True
    numbers = (int, float)
    return (isinstance(a, numbers) and isinstance(b, numbers) and not isinstance(a, bool)
            and not isinstance(b, bool) and a == b)


def shape_words(shape: tuple, words: str) -> str:
    """``(B, A, D) = (3, 4, 2)``: the contract's letters with the sizes checked."""
    return f"{words} = {tuple(shape)}" if words else str(tuple(shape))
