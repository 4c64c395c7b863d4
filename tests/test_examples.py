"""The example plug-in distributions in examples/, checked without installing them.

Each distribution's entry points are read from its own ``pyproject.toml`` and
registered as pip would (a ``.dist-info`` on ``sys.path``), so what is tested
is what ``pip install ./examples/NAME`` gives. CI also installs them for real
and runs their own tests (``.ci/run``).
"""

from __future__ import annotations

import re
import tomllib
from pathlib import Path

import numpy as np
import pytest

import formation
import formation.testing
from formation.registry import registry, reset_registry

ROOT = Path(__file__).resolve().parents[1]
EXAMPLES = ROOT / "examples"
GUSTS = EXAMPLES / "formation-gusts"
TUTORIAL = EXAMPLES / "tutorial-plugin"


def register(tmp_path, monkeypatch, project: Path) -> dict:
    """Put ``project`` on sys.path with a dist-info holding its pyproject's entry points."""
    meta = tomllib.loads((project / "pyproject.toml").read_text())["project"]
    info = tmp_path / f"{meta['name'].replace('-', '_')}-{meta['version']}.dist-info"
    info.mkdir()
    (info / "METADATA").write_text(f"Metadata-Version: 2.1\nName: {meta['name']}\n"
                                   f"Version: {meta['version']}\n")
    groups = meta["entry-points"]
    (info / "entry_points.txt").write_text("\n".join(
        f"[{group}]\n" + "".join(f"{n} = {v}\n" for n, v in items.items())
        for group, items in groups.items()))
    monkeypatch.syspath_prepend(str(project))
    monkeypatch.syspath_prepend(str(tmp_path))
    reset_registry()
    return groups


@pytest.fixture
def gusts(tmp_path, monkeypatch):
    yield register(tmp_path, monkeypatch, GUSTS)
    reset_registry()


@pytest.fixture
def tutorial(tmp_path, monkeypatch):
    yield register(tmp_path, monkeypatch, TUTORIAL)
    reset_registry()


# -- formation-gusts -----------------------------------------------------------------------

def test_gusts_entry_points_name_conforming_plugins(gusts):
    assert gusts == {"formation.terms": {"wind-gusts": "formation_gusts.gusts:WindGusts"},
                     "formation.metrics": {"procrustes-shape-error":
                                           "formation_gusts.shape:ProcrustesShapeError"}}
    reports = formation.testing.check_registered("terms", "wind-gusts")
    reports.update(formation.testing.check_registered("metrics", "procrustes-shape-error"))
    assert {e.distribution for g in ("terms", "metrics") for e in registry().entries(g)
            if e.name in ("wind-gusts", "procrustes-shape-error")} == {"formation-gusts"}
    assert len(reports) == 2


def test_gusts_scenario_runs_and_reports_the_shape(gusts):
    scenario = formation.load_scenario(GUSTS / "scenarios" / "gusts.yaml", {"time.horizon": 15.0})
    result = formation.simulate(scenario)
    assert result.feasible[0] and np.isfinite(result.metrics["shape_error"][0])
    assert scenario.objective.constraints[0].metric == "shape_error"


def test_gusts_scenario_is_not_bundled():
    assert "gusts" not in formation.scenario.loading.bundled_names()


# -- the tutorial's package ------------------------------------------------------------------

def test_tutorial_plugin_is_listed_conforms_and_is_tunable(tutorial):
    assert tutorial == {"formation.terms": {"tether": "formation_tether.tether:Tether"}}
    formation.testing.check_registered("terms", "tether")
    scenario = formation.load_scenario(TUTORIAL / "tether.yaml", {"time.horizon": 12.0})
    assert [v.sets for v in scenario.design.variables] == [
        "controller.gains.avoidance.leash", "controller.terms.leash.length"]
    assert [v.unit for v in scenario.design.variables] == ["1/s^2", "m"]
    result = formation.simulate(scenario, [[0.0, 20.0], [0.5, 5.0]])
    assert result.feasible.all()


def code_blocks(text: str) -> dict[str, str]:
    """Code blocks of docs/plugins.md preceded by ``<!-- file: PATH -->``, by PATH."""
    pattern = re.compile(r"<!-- file: (\S+) -->\n```[a-z]*\n(.*?)```", re.S)
    return {path: body for path, body in pattern.findall(text)}


def test_the_tutorial_in_docs_is_the_tutorial_package():
    blocks = code_blocks((ROOT / "docs" / "plugins.md").read_text(encoding="utf-8"))
    files = sorted(str(p.relative_to(TUTORIAL)) for p in TUTORIAL.rglob("*") if p.is_file()
                   and not any(part.startswith((".", "__pycache__", "build")) or
                               part.endswith(".egg-info") for part in p.relative_to(TUTORIAL).parts))
    assert sorted(blocks) == files
    for path, body in blocks.items():
        assert (TUTORIAL / path).read_text(encoding="utf-8") == body, path
