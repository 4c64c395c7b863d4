"""Shared fixtures: the bundled paper scenario and its published design vectors.

Simulations of the paper are the slow part of the suite (about 0.1-0.3 s for
a tuned design, 1.5 s for the initial one), so results that several tests
compare against are computed once per session.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import formation

DATA = Path(__file__).parent / "data"


@pytest.fixture(scope="session")
def data_dir() -> Path:
    return DATA


@pytest.fixture(scope="session")
def paper():
    """The faithful paper scenario (do not mutate its model in a test)."""
    return formation.load_scenario("paper")


@pytest.fixture(scope="session")
def references(paper) -> np.ndarray:
    """The three published design vectors (initial, fmincon, GA), shape (3, 6)."""
    return np.array([ref["design"] for ref in paper.references], dtype=np.float64)


@pytest.fixture(scope="session")
def reference_batch(paper, references):
    """The three published designs simulated in one batch."""
    return formation.simulate(paper, references)


@pytest.fixture(scope="session")
def reference_alone(paper, references):
    """The three published designs simulated one by one."""
    return [formation.simulate(paper, x) for x in references]


@pytest.fixture(scope="session")
def base_path() -> Path:
    """A small valid scenario (30 s horizon) that the bad_*.yaml files break."""
    return DATA / "base.yaml"


SLOW_LIST = Path(__file__).parent / "slow_tests.txt"


def pytest_collection_modifyitems(config, items):
    """Mark ``slow`` the tests listed in tests/slow_tests.txt (measured by
    scripts/slow_tests.py), so that ``pytest -m "not slow"`` is the fast subset."""
    if not SLOW_LIST.exists():
        return
    slow = {line.strip() for line in SLOW_LIST.read_text().splitlines()
            if line.strip() and not line.startswith("#")}
    for item in items:
        if item.nodeid in slow:
            item.add_marker(pytest.mark.slow)
