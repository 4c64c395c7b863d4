"""Plug-in discovery: did-you-mean, broken plug-ins, names claimed twice."""

from __future__ import annotations

import pytest

import formation
from formation import registry as registry_module
from formation.errors import PluginError, ScenarioError
from formation.interfaces import ControllerTerm
from formation.registry import GROUPS, Entry, Registry, registry, reset_registry, suggest


class FakeEntryPoint:
    """Stands in for importlib.metadata.EntryPoint: ``load`` returns or raises."""

    def __init__(self, obj=None, error: Exception | None = None):
        self.obj, self.error, self.loads = obj, error, 0

    def load(self):
        self.loads += 1
        if self.error is not None:
            raise self.error
        return self.obj


def make_term(**attrs):
    def acceleration(self, ctx, params):
        return ctx.velocities * 0.0
    return type("FakeTerm", (ControllerTerm,), {"acceleration": acceleration, **attrs})


def entry(name, obj=None, error=None, group="terms", dist="dist-a", value=None):
    return Entry(group, name, value or f"{dist.replace('-', '_')}:{name}", dist,
                 FakeEntryPoint(obj, error))


def test_get_returns_the_class_and_names_it():
    term = make_term()
    reg = Registry(entries=[entry("my-term", term)])
    assert reg.get("terms", "my-term") is term
    assert term.name == "my-term"
    assert reg.names("terms") == ["my-term"]
    assert reg.names("metrics") == []


def test_loading_happens_once():
    ep = FakeEntryPoint(make_term())
    reg = Registry(entries=[Entry("terms", "t", "m:T", "dist-a", ep)])
    assert ep.loads == 0                      # discovery does not import
    reg.get("terms", "t")
    reg.get("terms", "t")
    assert ep.loads == 1


def test_unknown_name_suggests_and_lists_installed():
    reg = Registry(entries=[entry("velocity-consensus", make_term()),
                            entry("leader-ring-spring", make_term())])
    with pytest.raises(PluginError) as caught:
        reg.get("terms", "velocity-consensu")
    message = str(caught.value)
    assert "unknown terms plug-in 'velocity-consensu'" in message
    assert "did you mean 'velocity-consensus'" in message
    assert "installed: leader-ring-spring, velocity-consensus" in message


def test_unknown_name_in_an_empty_group():
    with pytest.raises(PluginError, match="installed: none"):
        Registry(entries=[]).get("metrics", "anything")


def test_broken_plugin_is_reported_with_its_distribution_and_does_not_take_others_down():
    good = make_term()
    reg = Registry(entries=[
        entry("broken", error=ImportError("No module named 'scipy_nightly'"), dist="shaky-plugins"),
        entry("good", good, dist="solid-plugins"),
    ])
    assert reg.names("terms") == ["broken", "good"]
    with pytest.raises(PluginError) as caught:
        reg.get("terms", "broken")
    message = str(caught.value)
    assert "'broken'" in message and "(terms)" in message
    assert "distribution 'shaky-plugins'" in message
    assert "ImportError: No module named 'scipy_nightly'" in message
    assert reg.get("terms", "good") is good
    # the failure is remembered, not retried
    with pytest.raises(PluginError, match="failed to load"):
        reg.get("terms", "broken")


def test_plugin_raising_any_exception_at_import_is_contained():
    reg = Registry(entries=[entry("boom", error=RuntimeError("init failed"), dist="x")])
    with pytest.raises(PluginError, match="RuntimeError: init failed"):
        reg.get("terms", "boom")


def test_name_claimed_by_two_distributions_names_both():
    reg = Registry(entries=[
        entry("spring", make_term(), dist="alpha-formation", value="alpha.terms:Spring"),
        entry("spring", make_term(), dist="beta-formation", value="beta.terms:Spring"),
        entry("other", make_term(), dist="alpha-formation"),
    ])
    with pytest.raises(PluginError) as caught:
        reg.get("terms", "spring")
    message = str(caught.value)
    assert "'spring'" in message and "formation.terms" in message
    assert "'alpha-formation' (alpha.terms:Spring)" in message
    assert "'beta-formation' (beta.terms:Spring)" in message
    assert reg.conflicts and len(reg.conflicts) == 1
    reg.get("terms", "other")                 # the rest of the group still works


def test_same_name_in_different_groups_is_no_conflict():
    reg = Registry(entries=[entry("x", make_term(), group="terms"),
                            entry("x", make_term(), group="metrics")])
    assert reg.conflicts == []


def test_same_entry_seen_twice_is_no_conflict():
    term = make_term()
    reg = Registry(entries=[entry("t", term, dist="a", value="m:T"), entry("t", term, dist="a", value="m:T")])
    assert reg.conflicts == []
    assert reg.get("terms", "t") is term


def test_one_class_under_two_names_gets_a_subclass_per_name():
    term = make_term(name="first")
    reg = Registry(entries=[entry("first", term), entry("second", term, value="m:Second")])
    first, second = reg.get("terms", "first"), reg.get("terms", "second")
    assert first is term and first.name == "first"
    assert second is not term and issubclass(second, term) and second.name == "second"


def test_suggest():
    assert suggest("circel", ["circle", "square"]) == " (did you mean 'circle'?)"
    assert suggest("zzz", ["circle"]) == ""
    assert "or" in suggest("term", ["terms", "team"])


def test_real_registry_holds_every_builtin():
    reg = registry()
    assert set(GROUPS) >= {"dynamics", "terms", "schedules", "leaders", "obstacles", "limits",
                           "checks", "metrics", "optimisers"}
    expected = {
        "dynamics": ["double-integrator"],
        "terms": ["inverse-distance-repulsion", "velocity-consensus", "leader-ring-spring",
                  "leader-velocity-match", "obstacle-power-repulsion", "unit-vector-repulsion",
                  "leader-ring-integral"],
        "schedules": ["constant", "latched-distance-switch", "hysteresis-distance-switch"],
        "leaders": ["constant-velocity", "waypoints"],
        "obstacles": ["circle", "moving-circle"],
        "limits": ["norm-clip"],
        "checks": ["agent-separation", "obstacle-clearance", "finite-state"],
        "metrics": ["paper-settling", "hold-band-settling", "min-agent-distance",
                    "min-obstacle-clearance", "saturated-steps", "peak-speed", "control-effort"],
    }
    for group, names in expected.items():
        assert set(names) <= set(reg.names(group)), group
        for name in names:
            cls = reg.get(group, name)
            assert cls.name == name
            assert all(e.distribution == "formation-toolkit" for e in reg.entries(group)
                       if e.name == name)
    assert reg.conflicts == []


def test_reset_registry_rediscovers():
    first = registry()
    reset_registry()
    try:
        second = registry()
        assert second is not first
        assert second.names("terms") == first.names("terms")
    finally:
        reset_registry()


def test_scenario_with_a_broken_plugin_names_it_and_loads_otherwise(monkeypatch, base_path):
    real = registry()
    entries = [e for g in GROUPS for e in real.entries(g)]
    broken = entry("wobbly-drag", error=ImportError("cannot import name 'jit'"), group="dynamics",
                   dist="wobbly-dynamics")
    monkeypatch.setattr(registry_module, "_REGISTRY", Registry(entries=[*entries, broken]))
    formation.load_scenario(base_path)        # the broken plug-in is not needed: loads
    with pytest.raises(ScenarioError) as caught:
        formation.load_scenario(base_path, overrides={"dynamics.kind": "wobbly-drag"})
    message = str(caught.value)
    assert caught.value.path == "dynamics.kind"
    assert "distribution 'wobbly-dynamics'" in message and "failed to load" in message


# -- end to end: distributions installed on sys.path, found by importlib.metadata -------------

import subprocess  # noqa: E402
import sys  # noqa: E402
import textwrap  # noqa: E402

TERM_SOURCE = textwrap.dedent('''
    import numpy as np
    from formation.interfaces import ControllerTerm
    from formation.params import Param


    class {name}(ControllerTerm):
        """{doc}"""

        params = (Param("gain", "1/s", "damping weight", role="gain", lower=0.0),
                  Param("reach", "m", "how far it acts", 3.0, lower=0.0, role="tunable"))

        def acceleration(self, ctx, params):
            return -params["gain"][:, None, None] * (ctx.velocities - ctx.leader_velocity[:, None, :])
''')


def install_fake_distribution(root, dist, module, source, entry_points):
    """A distribution as pip leaves it: a module and a ``.dist-info`` with its entry points."""
    (root / f"{module}.py").write_text(source)
    info = root / f"{dist.replace('-', '_')}-1.0.dist-info"
    info.mkdir()
    (info / "METADATA").write_text(f"Metadata-Version: 2.1\nName: {dist}\nVersion: 1.0\n")
    lines = [f"[{group}]\n" + "".join(f"{n} = {v}\n" for n, v in items.items())
             for group, items in entry_points.items()]
    (info / "entry_points.txt").write_text("\n".join(lines))


@pytest.fixture
def third_parties(tmp_path, monkeypatch):
    """Four distributions: two claiming one name, one that fails to import, one that works."""
    terms = "formation.terms"
    install_fake_distribution(tmp_path, "alpha-formation", "alpha_mod",
                              TERM_SOURCE.format(name="Spring", doc="Alpha's spring."),
                              {terms: {"spring": "alpha_mod:Spring"}})
    install_fake_distribution(tmp_path, "beta-formation", "beta_mod",
                              TERM_SOURCE.format(name="Spring", doc="Beta's spring."),
                              {terms: {"spring": "beta_mod:Spring"}})
    install_fake_distribution(tmp_path, "shaky-formation", "shaky_mod",
                              "import numpy_nightly_that_does_not_exist\n",
                              {terms: {"shaky": "shaky_mod:Term"}})
    install_fake_distribution(tmp_path, "solid-formation", "solid_mod",
                              TERM_SOURCE.format(name="Damper", doc="A solid damper."),
                              {terms: {"solid-damper": "solid_mod:Damper"},
                               "formation.metrics": {"not-a-metric": "solid_mod:Damper"}})
    monkeypatch.syspath_prepend(str(tmp_path))
    reset_registry()
    yield tmp_path
    reset_registry()


def test_installed_third_parties_broken_and_conflicting_do_not_stop_the_others(third_parties):
    reg = registry()
    assert {"spring", "shaky", "solid-damper"} <= set(reg.names("terms"))
    with pytest.raises(PluginError) as caught:
        reg.get("terms", "spring")
    message = str(caught.value)
    assert "'alpha-formation' (alpha_mod:Spring)" in message
    assert "'beta-formation' (beta_mod:Spring)" in message
    with pytest.raises(PluginError) as caught:
        reg.get("terms", "shaky")
    message = str(caught.value)
    assert "'shaky'" in message and "distribution 'shaky-formation'" in message
    assert "ModuleNotFoundError" in message and "numpy_nightly_that_does_not_exist" in message
    assert reg.get("terms", "solid-damper").__doc__ == "A solid damper."
    assert reg.get("terms", "velocity-consensus").name == "velocity-consensus"   # built-ins unharmed
    with pytest.raises(PluginError, match="not a subclass of formation.interfaces.Metric"):
        reg.get("metrics", "not-a-metric")


def test_a_scenario_uses_an_installed_third_party_term(third_parties, base_path):
    scenario = formation.load_scenario(base_path, {
        "controller.terms.extra": {"kind": "solid-damper"},
        "controller.gains.cruise.extra": 0.1, "controller.gains.avoidance.extra": 0.2,
        "time.horizon": 2.0})
    assert type(scenario.model.terms["extra"]).name == "solid-damper"
    assert formation.simulate(scenario).feasible[0]


def run_cli(*args, path):
    env = {**__import__("os").environ, "PYTHONPATH": str(path)}
    # run from the temporary folder: in the checkout's root, ./formation would shadow the
    # installed package (which alone has formation.cli) when the toolkit is not installed editable
    done = subprocess.run([sys.executable, "-m", "formation.cli.main", *args], capture_output=True,
                          text=True, env=env, timeout=120, cwd=path)
    assert "Traceback" not in done.stderr, done.stderr
    return done


def test_formation_plugins_lists_broken_conflicting_and_working_plugins(third_parties):
    done = run_cli("plugins", path=third_parties)
    assert done.returncode == 0, done.stderr
    out = done.stdout
    shaky = next(line for line in out.splitlines() if line.split()[:1] == ["shaky"])
    assert "shaky-formation" in shaky and "BROKEN: ModuleNotFoundError" in shaky
    assert "conflicts:" in out and "'alpha-formation'" in out and "'beta-formation'" in out
    spring = next(line for line in out.splitlines() if line.split()[:1] == ["spring"])
    assert "CONFLICT: claimed by two distributions" in spring
    lines = out.splitlines()
    solid = next(i for i, line in enumerate(lines) if line.split()[:1] == ["solid-damper"])
    assert "solid-formation" in lines[solid] and "A solid damper." in lines[solid]
    assert lines[solid + 1].split() == ["parameters:", "gain", "[1/s]", "gain,", "reach", "[m]",
                                        "=", "3.0", "tunable"]
    assert "paper-settling" in out                          # the built-ins are still listed


def test_formation_plugins_name_shows_one_with_units(third_parties):
    done = run_cli("plugins", "solid-damper", path=third_parties)
    assert done.returncode == 0, done.stderr
    rows = {line.split()[0]: line.split() for line in done.stdout.splitlines()[3:] if line.strip()}
    assert rows["gain"][:4] == ["gain", "1/s", "(gain", "table)"]
    assert rows["reach"][:4] == ["reach", "m", "3.0", "tunable"]
    assert "controller.terms.solid_damper: {kind: solid-damper}" in done.stdout
    assert "design sets: controller.terms.solid_damper.reach" in done.stdout
    broken = run_cli("plugins", "shaky", path=third_parties)
    assert broken.returncode == 0
    assert "from shaky-formation" in broken.stdout and "BROKEN: ModuleNotFoundError" in broken.stdout


# -- the plug-in API's version (issue 27) ----------------------------------------------------
def _obstacle_class(**body):
    from formation.interfaces import Obstacle

    return type("Stranger", (Obstacle,), {"radius": 1.0, "__module__": "stranger.obstacles", **body})


def test_an_obstacle_written_for_the_old_measure_is_refused_at_load_naming_what_changed():
    from formation.registry import _not_a_plugin

    old = _obstacle_class(measure=lambda self, positions: positions)
    message = _not_a_plugin("obstacles", old)
    assert message.startswith("TypeError: Stranger.measure(self, positions) cannot take the contract's")
    assert "Obstacle.measure(self, positions, t, params)" in message
    assert "API 2: measure(positions, t, params): the time and the obstacle's tunables" in message


def test_a_plugin_declaring_a_newer_api_is_told_to_upgrade():
    from formation.interfaces import API_VERSION
    from formation.registry import _not_a_plugin

    future = _obstacle_class(api_version=API_VERSION + 1,
                             measure=lambda self, positions, t, params: None)
    assert _not_a_plugin("obstacles", future) == (
        f"TypeError: Stranger declares plug-in api_version {API_VERSION + 1}; this formation "
        f"implements API {API_VERSION}: upgrade formation")


def test_every_builtin_fits_the_current_api():
    from formation.registry import GROUPS, _not_a_plugin, registry

    for group in GROUPS:
        for entry in registry().entries(group):
            if entry.distribution == "formation-toolkit":
                assert _not_a_plugin(group, entry.load()) is None, entry.name


def test_an_outdated_plugin_is_one_line_at_validate_time(tmp_path):
    from formation.registry import Entry, Registry, _not_a_plugin

    old = _obstacle_class(measure=lambda self, positions: positions)
    entry = Entry("obstacles", "stranger", "stranger.obstacles:Stranger", "stranger-dist")

    class _Point:
        def load(self):
            return old

    entry._entry_point = _Point()
    with pytest.raises(Exception) as caught:
        entry.load()
    text = str(caught.value)
    assert "\n" not in text and "from distribution 'stranger-dist' failed to load" in text
    assert "Obstacle.measure(self, positions, t, params)" in text
    assert _not_a_plugin("obstacles", old) in text
