"""The strict scenario loader: every error names ``file:line: dotted.path: what``."""

from __future__ import annotations

import numpy as np
import pytest
import yaml

import formation
from formation.errors import ScenarioError
from formation.scenario.loading import bundled_names, scenario_from_text

# file in tests/data, line, dotted path, words the message must contain
BAD_FILES = [
    ("bad_syntax.yaml", 8, "", ["YAML syntax error", "mapping values are not allowed"]),
    ("bad_duplicate_key.yaml", 9, "time.dt", ["duplicate key 'dt'", "first given on line 7"]),
    ("bad_unknown_section.yaml", 20, "obstacle", ["unknown key", "did you mean 'obstacles'",
                                                  "expected one of"]),
    ("bad_unknown_component_key.yaml", 27, "controller.terms.spring.ring_radus",
     ["unknown parameter of leader-ring-spring", "did you mean 'ring_radius'"]),
    ("bad_wrong_type.yaml", 8, "time.horizon", ["expected a number > 0", "got 'thirty'"]),
    ("bad_negative_dt.yaml", 7, "time.dt", ["expected a number > 0", "got -0.1"]),
    ("bad_unknown_kind.yaml", 26, "controller.terms.consensus.kind",
     ["unknown terms plug-in 'velocity-consensu'", "did you mean 'velocity-consensus'",
      "installed:", "inverse-distance-repulsion"]),
    ("bad_positions_count.yaml", 16, "agents.initial.positions",
     ["expected 4 entries (agents.count), got 3"]),
    ("bad_vector_dim.yaml", 19, "agents.initial.positions[2]",
     ["expected 2 components (agents.dim), got 3"]),
    ("bad_leader_dim.yaml", 19, "leader.start", ["expected 2 components (agents.dim), got 3"]),
    ("bad_initial_bounds.yaml", 52, "design[1].initial", ["expected within [20, 500], got 600"]),
    ("bad_design_target.yaml", 51, "design[0].sets", ["unknown term 'obstacles'",
                                                      "did you mean 'obstacle'"]),
    ("bad_missing_gain.yaml", 39, "controller.gains.avoidance.damping",
     ["is missing", "give it here or set it by a design variable"]),
]


@pytest.mark.parametrize("name, line, path, words", BAD_FILES, ids=[c[0] for c in BAD_FILES])
def test_bad_file_names_the_place(data_dir, name, line, path, words):
    source = str(data_dir / name)
    with pytest.raises(ScenarioError) as caught:
        formation.load_scenario(source)
    error = caught.value
    assert (error.source, error.line, error.path) == (source, line, path)
    prefix = f"{source}:{line}: {path}: " if path else f"{source}:{line}: "
    assert str(error).startswith(prefix), str(error)
    for word in words:
        assert word in str(error)


def test_base_file_is_valid(base_path):
    scenario = formation.load_scenario(base_path)
    assert scenario.name == "base"
    assert scenario.design.names == ["k_obs", "d_react"]
    assert scenario.modes == ("cruise", "avoidance")
    assert scenario.model.steps == 300


def test_bad_files_differ_from_base_in_one_place(data_dir, base_path):
    """Each bad file is base.yaml with one defect (so its error is the only one)."""
    base = base_path.read_text().splitlines()[2:]
    for name, *_ in BAD_FILES:
        lines = (data_dir / name).read_text().splitlines()[2:]
        if len(lines) == len(base):
            assert sum(a != b for a, b in zip(base, lines)) == 1, name


# -- overrides --------------------------------------------------------------------

@pytest.mark.parametrize("overrides", [{"time.dt": "abc"}, ["time.dt=abc"]])
def test_override_error_names_the_option(base_path, overrides):
    with pytest.raises(ScenarioError) as caught:
        formation.load_scenario(base_path, overrides=overrides)
    error = caught.value
    assert error.source.startswith("--set")
    assert error.path == "time.dt"
    assert error.line is None
    assert str(error).startswith("--set")
    assert "time.dt: expected a number > 0, got 'abc'" in str(error)


@pytest.mark.parametrize("item, words", [
    ("time", "expected PATH=VALUE"),
    ("=3", "expected PATH=VALUE"),
    ("time.dtt=0.1", "did you mean 'dt'"),
    ("agents.initial.positions[7]=[1, 2]", "expected an index below 4"),
    ("dynamics.integrator=euler", "expected one of zoh, rk4"),
    ("leader.kind=nope", "unknown leaders plug-in 'nope'"),
    ("controller.gains.avoidance.damping=-1", "expected a number >= 0"),
    ("controller.terms.spring.ring_radius=[1", "YAML syntax error"),
])
def test_override_errors(base_path, item, words):
    with pytest.raises(ScenarioError) as caught:
        formation.load_scenario(base_path, overrides=[item])
    assert caught.value.source.startswith("--set")
    assert words in str(caught.value)


def test_override_values_are_parsed_as_yaml(base_path):
    scenario = formation.load_scenario(base_path, overrides=["time.dt=1e-3", "time.horizon=1",
                                                             "limits.max_speed=null",
                                                             "dynamics.integrator=rk4"])
    assert scenario.model.dt == 0.001 and isinstance(scenario.model.dt, float)
    assert scenario.model.steps == 1000
    assert scenario.model.limits.max_speed is None
    assert scenario.model.dynamics.integrator == "rk4"
    assert scenario.tree["time"]["dt"] == 0.001


def test_overrides_change_the_result(references):
    base = formation.simulate(formation.load_scenario("paper"), references[1])
    for overrides in ({"time.dt": 0.05}, ["time.dt=0.05"]):
        changed = formation.load_scenario("paper", overrides=overrides)
        assert changed.model.dt == 0.05
        assert changed.model.steps == 60000
        result = formation.simulate(changed, references[1])
        assert result.settled[0]
        assert result.settling_time[0] != base.settling_time[0]


def test_dict_and_list_overrides_agree():
    a = formation.load_scenario("paper", overrides={"time.horizon": 20, "controller.terms.obstacle.reach": 25})
    b = formation.load_scenario("paper", overrides=["time.horizon=20", "controller.terms.obstacle.reach=25"])
    assert a.tree == b.tree
    assert a.model.terms["obstacle"].reach == b.model.terms["obstacle"].reach == 25.0


def test_override_may_add_a_missing_field(base_path):
    scenario = formation.load_scenario(base_path, overrides={"limits.max_speed": 10.0})
    assert scenario.model.limits.max_speed == 10.0


# -- numbers, round trips ----------------------------------------------------------

def test_exponent_numbers_load_as_floats(base_path):
    text = base_path.read_text().replace("  dt: 0.1\n", "  dt: 1e-1\n")
    scenario = scenario_from_text(text, "inline.yaml")
    assert scenario.model.dt == 0.1
    assert isinstance(scenario.tree["time"]["dt"], float)


def test_scenario_from_text_names_its_source():
    with pytest.raises(ScenarioError) as caught:
        scenario_from_text("name: x\ntime: {dt: 0.1}\n", "mine.yaml")
    assert str(caught.value).startswith("mine.yaml:2: time.horizon: required field is missing")


def test_top_level_must_be_a_mapping():
    with pytest.raises(ScenarioError, match="expected a mapping of sections"):
        scenario_from_text("- 1\n- 2\n", "list.yaml")


def test_missing_file_and_unknown_bundled_name():
    with pytest.raises(ScenarioError) as caught:
        formation.load_scenario("papr")
    message = str(caught.value)
    assert "did you mean 'paper'" in message and "bundled:" in message


def test_bundled_scenarios_load():
    names = bundled_names()
    assert "paper" in names
    for name in names:
        scenario = formation.load_scenario(name)
        assert scenario.name
        assert len(scenario.design) >= 1
        assert formation.load_scenario(f"{name}.yaml").tree == scenario.tree


def test_with_design_round_trips_through_yaml(tmp_path, paper, references):
    design = references[2]
    tree = paper.with_design(design)
    path = tmp_path / "ga.yaml"
    path.write_text(yaml.safe_dump(tree, sort_keys=False))
    again = formation.load_scenario(path)
    assert np.array_equal(again.design.initial, design)
    assert again.gains.keys() == paper.gains.keys()
    assert {m: t.keys() for m, t in again.gains.items()} == {m: t.keys() for m, t in paper.gains.items()}
    # the gain table in the file says what the design sets
    assert again.gains["avoidance"]["leader_spring"]["gain"] == pytest.approx(design[2] * 0.01)
    ours = formation.simulate(paper, design)
    theirs = formation.simulate(again)
    for name in ours.metrics:
        assert np.array_equal(ours.metrics[name], theirs.metrics[name], equal_nan=True), name
    assert np.array_equal(ours.steps, theirs.steps)
    assert round(float(theirs.settling_time[0]), 1) == 34.7


def test_tree_dump_loads_back_to_the_same_scenario(tmp_path, base_path):
    scenario = formation.load_scenario(base_path, overrides={"time.horizon": 10})
    path = tmp_path / "dumped.yaml"
    path.write_text(yaml.safe_dump(scenario.tree, sort_keys=False))
    again = formation.load_scenario(path)
    assert again.tree == scenario.tree
    assert again.model.steps == 100


def test_design_gain_written_twice_must_agree(base_path):
    text = base_path.read_text().replace("      damping: 1.68\n", "      damping: 1.68\n      obstacle: 5.0\n")
    with pytest.raises(ScenarioError) as caught:
        scenario_from_text(text, "twice.yaml")
    assert caught.value.path == "controller.gains.avoidance.obstacle"
    assert "design variable k_obs sets this gain" in str(caught.value)
    same = base_path.read_text().replace("      damping: 1.68\n", "      damping: 1.68\n      obstacle: 22.0\n")
    assert scenario_from_text(same, "agree.yaml").gains["avoidance"]["obstacle"]["gain"] == 22.0


def test_gain_in_a_term_block_is_pointed_at_the_gain_table(base_path):
    text = base_path.read_text().replace("{kind: velocity-consensus}", "{kind: velocity-consensus, gain: 1}")
    with pytest.raises(ScenarioError) as caught:
        scenario_from_text(text, "gain.yaml")
    assert caught.value.path == "controller.terms.consensus.gain"
    assert "gains are set in controller.gains" in str(caught.value)


def test_design_initial_outside_parameter_domain_is_refused(base_path):
    text = base_path.read_text().replace("lower: 0, upper: 100, initial: 22", "lower: -5, upper: 100, initial: 22")
    with pytest.raises(ScenarioError) as caught:
        scenario_from_text(text, "negative.yaml")
    assert caught.value.path == "design[0].lower"
    assert "after scaling" in str(caught.value)


def test_settling_must_be_a_settling_metric(base_path):
    text = base_path.read_text().replace("settling: {kind: paper-settling, tolerance: 0.05}",
                                         "settling: {kind: peak-speed}")
    with pytest.raises(ScenarioError) as caught:
        scenario_from_text(text, "settle.yaml")
    assert caught.value.path == "settling.kind"
    assert "expected a settling metric" in str(caught.value)


def test_horizon_shorter_than_a_step(base_path):
    text = base_path.read_text().replace("  horizon: 30.0\n", "  horizon: 0.01\n")
    with pytest.raises(ScenarioError) as caught:
        scenario_from_text(text, "short.yaml")
    assert (caught.value.line, caught.value.path) == (8, "time.horizon")


def test_infinite_horizon_is_refused(base_path):
    with pytest.raises(ScenarioError) as caught:
        formation.load_scenario(base_path, overrides=["time.horizon=.inf"])
    assert caught.value.path == "time.horizon"
    assert "finite" in str(caught.value)


def test_absurd_horizon_is_refused(base_path):
    with pytest.raises(ScenarioError, match="at most"):
        formation.load_scenario(base_path, overrides=["time.horizon=1e300"])
