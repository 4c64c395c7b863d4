"""Comparing two engines' outcomes in tests."""

from __future__ import annotations

import numpy as np


def assert_identical(a, b):
    """Two outcomes agree bit for bit: steps, failures, settled, every metric, partial."""
    assert np.array_equal(a.steps, b.steps)
    assert a.failure == b.failure
    assert np.array_equal(a.settled, b.settled)
    assert a.metrics.keys() == b.metrics.keys()
    for name in a.metrics:
        assert np.array_equal(a.metrics[name], b.metrics[name], equal_nan=True), name
    assert np.array_equal(a.partial, b.partial, equal_nan=True)
