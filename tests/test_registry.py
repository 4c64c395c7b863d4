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
                  "leader-velocity-match", "obstacle-power-repulsion", "unit-vector-repulsion"],
        "schedules": ["constant", "latched-distance-switch", "hysteresis-distance-switch"],
        "leaders": ["constant-velocity", "waypoints"],
        "obstacles": ["circle"],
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
