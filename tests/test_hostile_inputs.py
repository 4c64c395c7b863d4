"""Hostile input: every bad file and command line is one line and exit 2, fast and small.

``tests/data/hostile/`` holds the files (regenerated only by hand; each
breaks one thing: bytes, encodings, nesting, aliases, tags, sizes, values),
and ``EXPECTED.tsv`` the exit code and exact message of each. The command
lines are below. A hypothesis test mutates the bundled scenarios (types,
values, structure, bytes): the loader accepts them or raises the toolkit's
own error, never anything else.
"""

from __future__ import annotations

import contextlib
import io
import os
import time
import tracemalloc
from pathlib import Path

import pytest
import yaml
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import formation
from formation.cli.main import main
from formation.errors import FormationError

HOSTILE = Path(__file__).parent / "data" / "hostile"
SECONDS = 5.0
BYTES = 2**30


@pytest.fixture(scope="module", autouse=True)
def warm_imports():
    """Import what the commands import, so the 5 s limit times the input, not a cold start."""
    from formation.registry import registry
    from formation.studies.optimisation_run import run_study  # noqa: F401

    for name in ("interior-point", "ga"):
        registry().get("optimisers", name)
    formation.simulate(formation.load_scenario("paper", overrides={"time.horizon": 1.0}))


def expected_files() -> list[tuple[str, int, str]]:
    lines = (HOSTILE / "EXPECTED.tsv").read_text(encoding="utf-8").splitlines()[1:]
    return [(name, int(code), message) for name, code, message in (line.split("\t") for line in lines)]


def run(*args: str, traced: bool = True) -> tuple[int, str, float, int]:
    """Exit code, stderr, seconds and peak traced bytes (0 untraced) of ``formation ARGS`` in this process."""
    err = io.StringIO()
    if traced:
        tracemalloc.start()
    begin = time.perf_counter()
    try:
        with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
            code = main(list(args))
        peak = tracemalloc.get_traced_memory()[1] if traced else 0
    finally:
        tracemalloc.stop()
    return code, err.getvalue(), time.perf_counter() - begin, peak


def assert_one_line(code, err, seconds, peak, expected_code, expected):
    assert "Traceback" not in err
    assert code == expected_code, err
    assert err == (f"formation: error: {expected}\n" if expected else "")
    assert seconds < SECONDS and peak < BYTES


def test_the_corpus_is_large_and_every_file_has_its_message():
    files = {p.name for p in HOSTILE.glob("*.yaml")}
    listed = {name for name, _, _ in expected_files()}
    assert files == listed and len(files) >= 60


@pytest.mark.parametrize("name, code, message", expected_files())
def test_a_hostile_file_is_one_line_and_exit_2(name, code, message, monkeypatch):
    monkeypatch.chdir(HOSTILE)
    assert_one_line(*run("validate", name), code, message)


DEEP = "[" * 3000 + "]" * 3000

COMMAND_LINES = [
    (["optimize", "--seed", "-1"], "Invalid value for '--seed': -1 is not in the range "
                                   "0<=x<=18446744073709551615. (see 'formation optimize --help')"),
    (["optimize", "--seed", str(2**64)], f"Invalid value for '--seed': {2**64} is not in the range "
                                         "0<=x<=18446744073709551615. (see 'formation optimize --help')"),
    (["compare", "--methods", ","], "Invalid value for '--methods': expected comma-separated names like "
                                    "ga,de, got ',' (see 'formation compare --help')"),
    (["compare", "--methods", "ga,,de"], "Invalid value for '--methods': empty name in 'ga,,de' (two "
                                         "commas, or one at an end) (see 'formation compare --help')"),
    (["compare", "--methods", "ga,ga"], "Invalid value for '--methods': ga given twice in 'ga,ga' "
                                        "(see 'formation compare --help')"),
    (["compare", "--methods", ""], "Invalid value for '--methods': expected comma-separated names like "
                                   "ga,de, got '' (see 'formation compare --help')"),
    (["optimize", "--method", "ga", "--option", "pop_size=1000000000000"], None),
    (["optimize", "--method", "ga", "--option", "pop_size=-1"], None),
    (["optimize", "--method", "random-search", "--option", "batch=10000000000"], None),
    (["optimize", "--option", "nonsense"], "--option: expected KEY=VALUE, got 'nonsense'"),
    (["optimize", "--budget", "0"], "Invalid value for '--budget': 0 is not in the range 1<=x<=1000000000. "
                                    "(see 'formation optimize --help')"),
    (["optimize", "--method", "no-such-method"], None),
    (["pareto", "--pop-size", "1000000000000", "--budget", "10"],
     "Invalid value for '--pop-size': expected an integer in [2, 100000], got 1000000000000 "
     "(see 'formation pareto --help')"),
    (["validate", "paper", "--set", "time.dt=5e-324"],
     "paper (bundled):15: time.horizon: expected at most 100,000,000 steps (horizon / dt), got inf "
     "(time.dt = 4.94066e-324)"),
    (["validate", "paper", "--set", "time.horizon=1e300"],
     "--set: time.horizon: expected at most 100,000,000 steps (horizon / dt), got 1e+301 (time.dt = 0.1)"),
    (["validate", "paper", "--set", "agents.count=1000000"],
     "--set: agents.count: expected an integer in [1, 4096], got 1000000"),
    (["validate", "paper", "--set", f"time.dt={DEEP}"],
     "--set time.dt:1: YAML syntax error: exceeded maximum nesting depth"),
    (["validate", "paper", "--set", "time.dt=" + "[" * 80 + "]" * 80],
     "--set time.dt:1: nested deeper than 64 levels"),
    (["validate", "paper", "--set", "time.dt=\x00"],
     "--set time.dt:1: byte offset 0: character U+0000 is not allowed in YAML"),
    (["validate", "/dev/null"], "/dev/null: expected a YAML file, got a device"),
    (["validate", "/dev/zero"], "/dev/zero: expected a YAML file, got a device"),
    (["simulate", "/dev/zero"], "/dev/zero: expected a YAML file, got a device"),
    (["optimize", "--budget", "1", "--out", "/dev/full"],
     "/dev/full: --out must be a directory; this is a file or a device"),
    (["simulate", "paper", "--design", "a,b"], None),
]


@pytest.mark.parametrize("args, expected", COMMAND_LINES, ids=[" ".join(a)[:60] for a, _ in COMMAND_LINES])
def test_a_hostile_command_line_is_one_line_and_exit_2(args, expected):
    code, err, seconds, peak = run(*args)
    assert "Traceback" not in err and code == 2, err
    assert err.startswith("formation: error: ") and err.count("\n") == 1
    if expected is not None:
        assert err == f"formation: error: {expected}\n"
    assert seconds < SECONDS and peak < BYTES


def test_the_option_limits_come_from_the_optimisers_declarations():
    code, err, _, _ = run("optimize", "--method", "ga", "--option", "pop_size=1000000000000")
    assert "pop_size" in err and "[2, 100000]" in err


def test_a_fifo_is_named_not_read(tmp_path):
    fifo = tmp_path / "pipe.yaml"
    os.mkfifo(fifo)
    assert_one_line(*run("validate", str(fifo)), 2, f"{fifo}: expected a YAML file, got a FIFO")


def test_a_file_over_the_size_limit_is_refused_before_parsing(tmp_path, monkeypatch):
    big = tmp_path / "big.yaml"
    with open(big, "w", encoding="utf-8") as stream:
        stream.write("name: big\nvalues:\n")
        stream.write("  - 1.0\n" * (12 * 2**20 // 8))
    assert_one_line(*run("validate", str(big)), 2, f"{big}: larger than the limit of 10485760 bytes; set "
                                                   f"FORMATION_MAX_SCENARIO_BYTES to read it anyway")
    monkeypatch.setenv("FORMATION_MAX_SCENARIO_BYTES", "100")
    code, err, _, _ = run("validate", "tests/data/base.yaml")
    assert code == 2 and "larger than the limit of 100 bytes" in err


def test_a_large_file_with_an_early_error_is_fast(tmp_path):
    text = (HOSTILE.parent / "base.yaml").read_text().replace("dt: 0.1", "dt: fast")
    big = tmp_path / "big.yaml"
    big.write_text(text + "\nnotes:\n" + "  - 1.0\n" * (2**18 // 8), encoding="utf-8")
    code, err, seconds, _ = run("validate", str(big), traced=False)  # tracing triples the time
    assert code == 2 and err.count("\n") == 1 and seconds < SECONDS


def test_a_bom_is_tolerated():
    text = (HOSTILE.parent / "base.yaml").read_bytes()
    assert formation.scenario.loading.scenario_from_text(b"\xef\xbb\xbf" + text, "bom.yaml").name == "base"


def test_the_api_refuses_wrong_types_with_the_toolkits_errors():
    with pytest.raises(TypeError, match="expected a scenario file path or a bundled scenario name, got int"):
        formation.load_scenario(123)
    with pytest.raises(FormationError):
        formation.load_scenario(123)


# -- hypothesis: mutations of the bundled scenarios ----------------------------------------
def bundled_texts() -> list[str]:
    return [formation.scenario.loading.resolve(name)[1] for name in formation.bundled_names()]


def paths_of(tree, prefix=()):
    if isinstance(tree, dict):
        for key, value in tree.items():
            yield prefix + (key,)
            yield from paths_of(value, prefix + (key,))
    elif isinstance(tree, list):
        for i, value in enumerate(tree):
            yield prefix + (i,)
            yield from paths_of(value, prefix + (i,))


VALUES = st.one_of(st.none(), st.booleans(), st.integers(min_value=-2**70, max_value=2**70),
                   st.floats(allow_nan=True, allow_infinity=True), st.text(max_size=20),
                   st.lists(st.floats(allow_nan=False, width=32), max_size=4),
                   st.dictionaries(st.text(max_size=8), st.integers(), max_size=3))


def replace_at(tree, path, value):
    node = tree
    for key in path[:-1]:
        node = node[key]
    node[path[-1]] = value


def assert_loads_or_refuses(data, source="mutated.yaml"):
    try:
        formation.scenario.loading.scenario_from_text(data, source)
    except FormationError as exc:
        assert "\n" not in str(exc).strip(), str(exc)


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.data())
def test_mutated_values_and_structure_load_or_raise_the_toolkits_error(data):
    text = data.draw(st.sampled_from(bundled_texts()))
    tree = yaml.safe_load(text)
    paths = list(paths_of(tree))
    for _ in range(data.draw(st.integers(1, 3))):
        path = data.draw(st.sampled_from(paths))
        action = data.draw(st.sampled_from(["replace", "delete", "wrap"]))
        try:
            node = tree
            for key in path[:-1]:
                node = node[key]
            if action == "delete":
                del node[path[-1]]
            elif action == "wrap":
                node[path[-1]] = [node[path[-1]]]
            else:
                node[path[-1]] = data.draw(VALUES)
        except (KeyError, IndexError, TypeError):
            continue  # an earlier mutation removed this path
    assert_loads_or_refuses(yaml.safe_dump(tree, allow_unicode=True))


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.data())
def test_mutated_bytes_load_or_raise_the_toolkits_error(data):
    raw = bytearray(data.draw(st.sampled_from(bundled_texts())).encode("utf-8"))
    for _ in range(data.draw(st.integers(1, 8))):
        position = data.draw(st.integers(0, len(raw) - 1))
        action = data.draw(st.sampled_from(["flip", "insert", "delete", "truncate"]))
        if action == "flip":
            raw[position] = data.draw(st.integers(0, 255))
        elif action == "insert":
            raw[position:position] = data.draw(st.binary(min_size=1, max_size=4))
        elif action == "delete":
            del raw[position]
        else:
            del raw[position:]
        if not raw:
            break
    assert_loads_or_refuses(bytes(raw))
