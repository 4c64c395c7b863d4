"""One name per quantity, the same options everywhere, progress on a terminal only, a frozen Scenario."""

from __future__ import annotations

import importlib
import io
import json
import pickle

import click
import numpy as np
import pytest
from click.testing import CliRunner

import formation
from formation import notices
from formation.scenario import metric_names
from formation.cli import progress as progress_module
from formation.cli.main import COMMANDS, main
from formation.cli.progress import Progress, stage
from formation.errors import ScenarioError
from formation.engine.fast import compile_note

LONG_COMMANDS = ("optimize", "compare", "pareto", "reproduce")
"""Commands that run a study (evaluations against a budget)."""


def run(*args: str) -> tuple[int, str, str]:
    """``formation ARGS`` in-process; (exit code, stdout, stderr)."""
    with CliRunner().isolation() as (stdout, stderr, _):
        code = main(list(args))
    return code, stdout.getvalue().decode(), stderr.getvalue().decode()


def commands() -> list[tuple[str, click.Command]]:
    """Every command, with the subcommands of a group (``plot field``)."""
    found = []
    for name, (target, _) in COMMANDS.items():
        module, _, attribute = target.partition(":")
        command = getattr(importlib.import_module(module), attribute)
        if isinstance(command, click.Group):
            found += [(f"{name} {sub}", c) for sub, c in command.commands.items()]
        else:
            found.append((name, command))
    return found


def option_names(command: click.Command) -> set[str]:
    return {opt for p in command.params if isinstance(p, click.Option) for opt in p.opts}


# -- every command: an example in --help, --json -------------------------------------------------

@pytest.mark.parametrize("name", [name for name, _ in commands()] + [""])
def test_every_help_has_an_example(name):
    code, out, _ = run(*name.split(), "--help")
    assert code == 0
    assert "Example" in out


@pytest.mark.parametrize("name, command", commands())
def test_every_command_has_json(name, command):
    assert "--json" in option_names(command), name


@pytest.mark.parametrize("name", ["pareto", "reproduce", "optimize", "compare"])
def test_studies_share_prefilter_and_option(name):
    command = dict(commands())[name]
    assert {"--prefilter", "--seed" if name in ("optimize", "reproduce", "pareto") else "--seeds",
            "--set", "--out", "--json"} <= option_names(command)
    if name != "reproduce":  # reproduce runs two fixed methods with their defaults
        assert "--option" in option_names(command)


def test_validate_json():
    code, out, err = run("validate", "paper", "--json")
    assert code == 0, err
    document = json.loads(out)
    assert document["valid"] is True
    assert document["agents"] == 4 and document["dim"] == 2
    assert document["design_variables"] == ["x1", "x2", "x3", "x4", "x5", "x6"]
    assert "min_obstacle_distance" in document["metrics"]


def test_validate_json_bad_input_is_one_line_exit_2():
    code, out, err = run("validate", "paper", "--set", "time.dt=-1", "--json")
    assert code == 2
    assert out == ""
    assert err.count("\n") == 1 and "time.dt" in err


def test_plugins_json_listing():
    code, out, err = run("plugins", "--json")
    assert code == 0, err
    document = json.loads(out)
    metrics = {p["name"]: p for p in document["groups"]["metrics"]}
    assert metrics["min-obstacle-clearance"]["facts"] == [
        "metric: result 'min_obstacle_distance' [m], better: max"]
    assert isinstance(document["conflicts"], list)


def test_plugins_json_one_plugin():
    code, out, err = run("plugins", "ga", "--json")
    assert code == 0, err
    (ga,) = json.loads(out)["plugins"]
    assert ga["group"] == "optimisers"
    pop_size = next(p for p in ga["parameters"] if p["name"] == "pop_size")
    assert pop_size["default"] == 100 and pop_size["kind"] == "int"
    assert ga["usage"][0].startswith("formation optimize SCENARIO --method ga")


# -- metric names: aliases in, result names out ----------------------------------------------------

@pytest.mark.parametrize("alias", ["obstacle_clearance", "clearance", "min-obstacle-clearance",
                                   "min_obstacle_distance", "min-obstacle-distance"])
def test_aliases_are_canonical(alias):
    assert metric_names.canonical(alias) == "min_obstacle_distance"


def test_every_parser_reports_the_result_name(paper):
    from formation.studies.pareto.study import parse_constraints
    from formation.studies.pareto.front import resolve_metric, resolve_objectives

    assert resolve_metric(paper, "clearance") == "min_obstacle_distance"
    assert resolve_objectives(paper, ["settling-time", "obstacle_clearance"]) == [
        "settling_time", "min_obstacle_distance"]
    (bound,) = parse_constraints(["separation>=2"], paper)
    assert (bound.metric, bound.min, bound.max) == ("min_agent_distance", 2.0, None)
    assert metric_names.resolve_metric(paper, "effort") == "control_effort"


def test_objective_section_aliases_become_result_names():
    scenario = formation.load_scenario("paper", [
        "objective.objectives=[settling_time, obstacle_clearance]",
        "objective.constraints=[{metric: clearance, min: 3}]"])
    assert scenario.objective.objectives == ("settling_time", "min_obstacle_distance")
    assert scenario.objective.constraints[0].metric == "min_obstacle_distance"


def test_unknown_metric_suggests_and_lists(paper):
    with pytest.raises(metric_names.MetricNameError, match=r"--metric: unknown metric 'clearanse' "
                                                           r"\(did you mean 'clearance'"):
        metric_names.resolve_metric(paper, "clearanse")
    with pytest.raises(ScenarioError, match="objective.metric: unknown metric 'setling_time'"):
        formation.load_scenario("paper", ["objective.metric=setling_time"])


def test_evaluate_reports_an_alias_under_the_result_name():
    code, out, err = run("evaluate", "paper", "--draws", "2", "--metric", "obstacle_clearance",
                         "--json")
    assert code == 0, err
    assert json.loads(out)["summary"]["metric"] == "min_obstacle_distance"
    assert err == ""   # not a terminal: no progress line


# -- compare --option METHOD.KEY=VALUE ------------------------------------------------------------

def test_compare_method_options():
    from formation.cli.compare import parse_method_options

    assert parse_method_options(["ga.pop_size=8", "de.pop_size=6", "ga.tag=null"],
                                ["ga", "de"]) == {"ga": {"pop_size": 8, "tag": None},
                                                  "de": {"pop_size": 6}}


@pytest.mark.parametrize("option, message", [
    ("pop_size=8", "--option: expected METHOD.KEY=VALUE"),
    ("gaa.pop_size=8", "'gaa' is not one of --methods (did you mean 'ga'?)"),
    ("ga.pop_sise=8", "pop_sise: unknown parameter of ga (did you mean 'pop_size'?)"),
])
def test_compare_bad_option_is_one_line_exit_2(option, message):
    code, out, err = run("compare", "paper", "--methods", "ga,random-search", "--budget", "2",
                         "--seeds", "1", "--option", option)
    assert code == 2
    assert message in err and err.count("\n") == 1


# -- progress: click's bar on a terminal, nothing otherwise ---------------------------------------

class _Best:
    objective = 34.5


class _Problem:
    def __init__(self, evaluations):
        self.evaluations = evaluations
        self.best = _Best()


def test_progress_draws_a_bar_when_enabled():
    stream = io.StringIO()
    bar = Progress(10, "ga", enabled=True, file=stream)
    for done in (2, 5, 10):
        bar(_Problem(done), None, done - 1)
    bar.close()
    text = stream.getvalue()
    assert "ga" in text and "10/10" in text and "100%" in text and "best 34.5" in text
    assert "/s" in text   # the rate


def test_progress_restarts_when_the_count_does():
    stream = io.StringIO()
    bar = Progress(4, "pareto", enabled=True, file=stream)
    bar(_Problem(4), None, 3)
    bar(_Problem(1), None, 0)   # the next seed's study
    bar.close()
    text = stream.getvalue()
    assert text.index(" 1/4 ") > text.index(" 4/4 ")


def test_progress_is_silent_when_disabled():
    stream = io.StringIO()
    with Progress(10, "ga", enabled=False, file=stream) as bar:
        bar(_Problem(5), None, 4)
        bar.step()
    assert stream.getvalue() == ""


class _Terminal(io.StringIO):
    def isatty(self):
        return True


def test_progress_follows_stderr(monkeypatch):
    monkeypatch.setattr("sys.stderr", io.StringIO())
    assert Progress(3).enabled is False
    monkeypatch.setattr("sys.stderr", _Terminal())
    assert Progress(3).enabled is True


def test_stage_prints_start_and_end_only_when_enabled():
    shown, hidden = io.StringIO(), io.StringIO()
    with stage("evaluate: 1 design x 8 draws", enabled=True, file=shown):
        pass
    with stage("evaluate", enabled=False, file=hidden):
        pass
    lines = shown.getvalue().splitlines()
    assert lines[0] == "evaluate: 1 design x 8 draws ..."
    assert lines[1].startswith("evaluate: 1 design x 8 draws: done in ")
    assert hidden.getvalue() == ""


def test_a_study_through_the_cli_is_silent_off_a_terminal():
    code, out, err = run("optimize", "paper", "--method", "random-search", "--budget", "3", "--json")
    assert code == 0, err
    assert err == ""
    assert json.loads(out)["evaluations"] == 3


def test_compile_note_when_the_cache_misses(monkeypatch):
    told = []
    monkeypatch.setattr(compile_note, "will_compile", lambda dispatchers: True)
    previous = notices.set_compile_notice(told.append)
    try:
        wrapped = compile_note.noting_compile(lambda x: x + 1, needed=lambda x: ["driver"])
        assert wrapped(1) == 2
    finally:
        notices.set_compile_notice(previous)
    assert len(told) == 2
    assert told[0].startswith("compiling the step loop")
    assert told[1].startswith("kernels compiled in ")


def test_no_compile_note_when_cached(monkeypatch):
    told = []
    monkeypatch.setattr(compile_note, "will_compile", lambda dispatchers: False)
    previous = notices.set_compile_notice(told.append)
    try:
        compile_note.noting_compile(lambda: None, needed=lambda: ["driver"])()
    finally:
        notices.set_compile_notice(previous)
    assert told == []


def test_the_note_looks_at_the_driver_the_run_uses(paper):
    from formation.engine.fast import drivers

    module, _ = drivers.loop_for(paper.model)
    one = paper.candidate_params(paper.design.initial[None, :])
    two = paper.candidate_params(np.repeat(paper.design.initial[None, :], 2, axis=0))
    assert drivers.run_drivers(paper.model, one) == [module.run_batch]
    assert drivers.run_drivers(paper.model, two, 2) == [module.run_batch]
    assert drivers.warm_drivers(paper.model) == [module.run_batch]


def test_a_driver_in_memory_will_not_compile(paper):
    from formation.engine.fast import drivers

    from formation.engine import fast

    fast.warmup(paper.model)   # compiles or loads the driver
    module, _ = drivers.loop_for(paper.model)
    assert compile_note.will_compile([module.run_batch]) is False


def test_cli_registers_the_compile_note_only_on_a_terminal(monkeypatch):
    previous = notices.set_compile_notice(None)
    try:
        monkeypatch.setattr(progress_module, "stderr_is_terminal", lambda: False)
        main(["--version"])
        assert notices._notice is None
        monkeypatch.setattr(progress_module, "stderr_is_terminal", lambda: True)
        main(["--version"])
        assert notices._notice is progress_module.print_compile_notice
    finally:
        notices.set_compile_notice(previous)


# -- Scenario: read-only from outside, changed through with_overrides ----------------------------

def test_gains_cannot_be_changed_in_place(paper):
    with pytest.raises(TypeError):
        paper.gains["avoidance"]["obstacle"]["gain"] = 1.0
    with pytest.raises(TypeError):
        paper.gains["avoidance"] = {}
    with pytest.raises(TypeError):
        del paper.gains["cruise"]


def test_references_and_design_cannot_be_changed_in_place(paper):
    with pytest.raises(TypeError):
        paper.references[0]["design"][0] = 99.0
    with pytest.raises(TypeError):
        paper.references[0]["published"]["settling_time"] = 1.0
    with pytest.raises((TypeError, AttributeError)):
        paper.design.variables.append(paper.design.variables[0])


def test_tree_is_a_copy(paper):
    tree = paper.tree
    tree["time"]["dt"] = 5.0
    assert paper.tree["time"]["dt"] == 0.1
    assert paper.model.dt == 0.1


def test_results_do_not_change_after_a_tried_mutation(paper):
    before = formation.simulate(paper, None).row(0)["settling_time"]
    with pytest.raises(TypeError):
        paper.gains["cruise"]["obstacle"]["gain"] = 1e6
    assert formation.simulate(paper, None).row(0)["settling_time"] == before


def test_with_overrides_returns_a_new_validated_scenario(paper):
    coarse = paper.with_overrides({"time.dt": 0.05, "controller.gains.cruise.obstacle": 3.0})
    assert coarse.model.dt == 0.05 and paper.model.dt == 0.1
    assert coarse.gains["cruise"]["obstacle"]["gain"] == 3.0
    assert paper.gains["cruise"]["obstacle"]["gain"] != 3.0
    assert paper.with_overrides(["time.dt=0.05"]).model.dt == 0.05


@pytest.mark.parametrize("overrides, path", [
    ({"time.dt": -1}, "time.dt"),
    ({"controller.gains.avoidance.obstacle": "strong"}, "controller.gains.avoidance.obstacle"),
    (["design[0].lower=x"], "design[0].lower"),
])
def test_with_overrides_revalidates(paper, overrides, path):
    with pytest.raises(ScenarioError) as caught:
        paper.with_overrides(overrides)
    assert caught.value.path == path
    assert path in str(caught.value)


def test_a_frozen_scenario_still_pickles_and_serialises(paper):
    again = pickle.loads(pickle.dumps(paper))
    assert again.gains == paper.gains
    assert json.loads(formation.output.to_json({"refs": paper.references}))["refs"][0]["label"] == \
        paper.references[0]["label"]


def test_with_model_leaves_the_original(paper):
    import dataclasses

    capped = paper.with_model(dataclasses.replace(paper.model, settling_cap=50.0))
    assert capped.model.settling_cap == 50.0
    assert paper.model.settling_cap != 50.0
    assert np.array_equal(capped.design.initial, paper.design.initial)


def test_constraint_is_one_option_in_optimize_and_pareto():
    """Issue 29: --constraint METRIC>=VALUE on both studies; in optimize it is the scenario's
    objective.constraints (the same run as writing them with --set), added to any given."""
    names = dict(commands())
    assert "--constraint" in option_names(names["optimize"]) and "--constraint" in option_names(names["pareto"])
    base = ("optimize", "paper", "--method", "random-search", "--budget", "12", "--json")
    code, by_option, _ = run(*base, "--constraint", "min_obstacle_distance>=60",
                             "--constraint", "final_leader_distance<=30")
    assert code == 0
    code, by_set, _ = run(*base, "--set", "objective.constraints=[{metric: min_obstacle_distance, "
                                          "min: 60}, {metric: final_leader_distance, max: 30}]")
    assert code == 0
    strip = lambda text: {k: v for k, v in json.loads(text).items() if k != "wall_time"}  # noqa: E731
    assert strip(by_option) == strip(by_set)
    code, plain, _ = run(*base)
    assert json.loads(plain)["feasible"] and not json.loads(by_option)["feasible"]  # 60 m: unmeetable
