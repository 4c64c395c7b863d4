"""Scenarios: strict YAML in, a validated, fully built :class:`Scenario` out.

A scenario composes plug-ins by name (``kind:``), sets their parameters,
gives the gain table (one set of gains per mode of the gain schedule) and
declares the design vector. Loading checks every field; an error names
``file:line: dotted.path: what was expected``. ``--set path=value`` overrides
(``overrides`` here) are applied to the parsed tree before validation.
"""

from __future__ import annotations

import copy
import functools
import math
import os
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np

from .design import DesignMap, DesignVariable
from .design_section import parse_design, resolve_design_targets
from .engine import ORDERS, CandidateParams, Model
from .errors import FormationTypeError, ScenarioError
from .frozen import freeze
from .initial import build_initial
from .interfaces import SettlingMetric
from .objective import parse_objective
from .overrides import apply_overrides, split_path
from .params import REQUIRED, Param
from .suggest import suggest
from .uncertainty import inline_samples, parse_uncertainty
from .validate import Where
from .yamlio import LocatedDict, LocatedList, decode, load_text, read_file

SECTIONS = ("name", "description", "time", "agents", "dynamics", "leader", "obstacles",
            "controller", "limits", "checks", "settling", "metrics", "design", "objective",
            "references", "uncertainty")
NAME = Param("name", "-", "scenario name", REQUIRED, kind="str")
DESCRIPTION = Param("description", "-", "what the scenario is for", "", kind="str")
TIME = (
    Param("dt", "s", "time step", REQUIRED, lower=0.0, lower_open=True),
    Param("horizon", "s", "longest simulated time", REQUIRED, lower=0.0, lower_open=True),
    Param("order", "-", "step order: paper (as the published numbers) or standard", "standard",
          kind="str", choices=ORDERS),
)
MAX_AGENTS = 1000
"""Most agents: pairwise arrays grow with agents squared (1000 agents: 16 MB per candidate)."""
AGENTS = (
    Param("count", "-", "number of agents", REQUIRED, kind="int", lower=1, upper=MAX_AGENTS),
    Param("dim", "-", "spatial dimension", 2, kind="int", lower=2, upper=3),
)
MAX_STEPS = 100_000_000
"""Longest run, in steps: beyond it a horizon is almost certainly a typo."""
DEFAULTS_FILE = "_defaults.yaml"
"""The defaults that name plug-ins (default and required metrics), data bundled beside the
scenarios (``scenarios/_defaults.yaml``): the core names no built-in plug-in."""


@functools.cache
def _defaults() -> tuple[tuple[str, ...], dict[str, str]]:
    source = f"{DEFAULTS_FILE} (bundled)"
    ref = resources.files("formation.scenarios") / DEFAULTS_FILE
    tree = load_text(decode(ref.read_bytes(), source), source)
    return tuple(str(k) for k in tree["metrics"]), {str(k): str(v) for k, v in tree["required"].items()}


def default_metrics() -> tuple[str, ...]:
    """Kinds of the metrics a scenario without a ``metrics:`` section measures, in order."""
    return _defaults()[0]


def required_metrics() -> dict[str, str]:
    """Result name -> metric kind of the metrics every scenario measures (added when missing)."""
    return dict(_defaults()[1])


def __getattr__(name):  # DEFAULT_METRICS and REQUIRED_METRICS, as before, read from the data
    if name == "DEFAULT_METRICS":
        return default_metrics()
    if name == "REQUIRED_METRICS":
        return required_metrics()
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


class Scenario:
    """A validated scenario: the built closed loop, its gain table and design map.

    A scenario does not change once built: its containers are read-only
    (assigning into ``gains`` or ``references`` raises ``TypeError``) and
    ``tree`` is a fresh copy on every access. A changed scenario comes from
    :meth:`with_overrides`, which validates it again.

    Attributes
    ----------
    name : str
    source : str
        File it was loaded from (or ``<string>``).
    tree : dict
        The scenario as plain data (overrides applied); dumping it as YAML
        gives a file that loads to the same scenario. A new copy on every
        access: editing it changes nothing (use :meth:`with_overrides`).
    model : Model
        The built components; :func:`formation.simulate` runs it.
    modes : tuple of str
        The gain schedule's modes.
    gains : FrozenDict
        ``gains[mode][term_id][gain_name]`` -> effective value, read-only.
    design : DesignMap
    objective : ObjectiveSpec
        What an optimiser minimises and how failures count.
    references : tuple of FrozenDict
        Published design vectors and figures (``label``, ``design``, ``published``), read-only.
    uncertainty : Uncertainty or None
        Which fields vary between draws, and how (:mod:`formation.uncertainty`).
    """

    def __init__(self, name, source, tree, model, modes, gains, design, objective, references,
                 uncertainty=None):
        self.name = name
        self.source = source
        self._tree = _plain(tree)
        self.model = model
        self.modes = tuple(modes)
        self.gains = freeze(gains)
        self.design = design
        self.objective = objective
        self.references = freeze(references)
        self.uncertainty = uncertainty

    @property
    def tree(self) -> dict:
        """The scenario as plain data: a deep copy, so editing it leaves the scenario as it is."""
        return copy.deepcopy(self._tree)

    def with_overrides(self, overrides) -> Scenario:
        """A new scenario: this one's tree with ``overrides`` applied, validated and built again.

        The one way to change a scenario; this one is left as it is.

        Parameters
        ----------
        overrides : dict or list of str
            ``{"time.dt": 0.05, "controller.gains.cruise.obstacle": 20.0}``, or
            ``["time.dt=0.05", ...]`` as ``--set`` takes them (values parsed as YAML).

        Returns
        -------
        Scenario

        Raises
        ------
        ScenarioError
            Naming the dotted path of the first invalid field.

        Examples
        --------
        >>> import formation
        >>> paper = formation.load_scenario("paper")
        >>> coarse = paper.with_overrides({"time.dt": 0.05})
        >>> coarse.model.dt, paper.model.dt
        (0.05, 0.1)
        """
        tree = _located(self.tree)  # so an error on an overridden value names --set, not a line
        apply_overrides(tree, overrides)
        return build(tree, self.source)

    def with_model(self, model: Model) -> Scenario:
        """A copy whose built components are ``model`` (not validated again; ``tree`` unchanged).

        For code that swaps a built component (a settling cap, another
        dynamics) without a scenario file describing it; anything a file can
        say goes through :meth:`with_overrides` instead.
        """
        other = copy.copy(self)
        other.model = model
        return other

    def __repr__(self) -> str:
        return f"Scenario({self.name!r}, agents={self.agents}, design={self.design.names})"

    @property
    def agents(self) -> int:
        return self.model.initial_positions.shape[-2]

    def candidate_params(self, design: np.ndarray) -> CandidateParams:
        """Per-candidate gains and tunables for design vectors ``(B, n)``."""
        batch = design.shape[0]
        model = self.model
        params = CandidateParams()
        params.components["dynamics"] = _tunables(model.dynamics, batch)
        for i, obstacle in enumerate(model.obstacles):
            params.components[f"obstacles[{i}]"] = _tunables(obstacle, batch)
        for term_id, term in model.terms.items():
            params.components[f"terms.{term_id}"] = _tunables(term, batch)
            params.gains[term_id] = {
                p.name: np.repeat(np.array([[self.gains[m][term_id][p.name] for m in self.modes]]),
                                  batch, axis=0)
                for p in term.gain_params()}
        params.components["schedule"] = _tunables(model.schedule, batch)
        if model.filter is not None:
            params.components["filter"] = _tunables(model.filter, batch)
        for metric in model.all_metrics:
            params.components[f"metrics.{metric.result_name}"] = _tunables(metric, batch)
        for target, values in self.design.effective(design):
            if target.component == "gains":
                params.gains[target.term][target.name][:, target.mode] = values
            else:
                params.components[target.component][target.name] = values
        return params

    def with_design(self, design) -> dict:
        """The scenario tree with ``design`` (raw, ``(n,)``) as its initial point.

        The gain table and parameters the design sets are written in too, so
        the file reads true and ``formation simulate`` on it reproduces the run.
        """
        design = self.design.as_batch(design)[0]
        tree = copy.deepcopy(inline_samples(self._tree, self.uncertainty))
        for entry, var, raw in zip(tree.get("design", []), self.design.variables, design):
            entry["initial"] = float(raw)
            _write_target(tree, var, float(raw) * var.scale)
        return tree


def _tunables(component, batch: int) -> dict[str, np.ndarray]:
    return component.tunable_values({}, batch)


def _write_target(tree: dict, var: DesignVariable, value: float) -> None:
    parts = split_path(var.sets)         # obstacles[0].radius -> obstacles, 0, radius
    node = tree
    for part in parts[:-1]:
        child = node[part] if isinstance(node, list) else node.setdefault(part, {})
        if isinstance(child, str):          # a component given by its kind alone
            child = {"kind": child}
            node[part] = child
        node = child
    last = parts[-1]
    if var.target.component == "gains" and isinstance(node.get(last), dict):
        node[last][var.target.name] = value
    else:
        node[last] = value


# -- loading ------------------------------------------------------------------

def bundled_names() -> list[str]:
    """Names of the scenarios installed with the package."""
    return sorted(p.name[:-5] for p in resources.files("formation.scenarios").iterdir()
                  if p.name.endswith(".yaml") and not p.name.startswith("_"))


def resolve(path_or_name: str | Path) -> tuple[str, str]:
    """Source label and YAML text of a file path or a bundled scenario name.

    Files are read by :func:`formation.yamlio.read_file` (regular files only,
    size limit, UTF-8).
    """
    if not isinstance(path_or_name, (str, os.PathLike)):
        raise FormationTypeError(f"expected a scenario file path or a bundled scenario name, got "
                                 f"{type(path_or_name).__name__}")
    path = Path(path_or_name)
    if path.exists() and not path.is_dir():
        return str(path), read_file(path)
    name = str(path_or_name)
    if name.endswith(".yaml") and not path.exists() and "/" not in name:
        name = name[:-5]
    if "/" not in name and name in bundled_names():
        ref = resources.files("formation.scenarios") / f"{name}.yaml"
        return f"{name} (bundled)", decode(ref.read_bytes(), f"{name} (bundled)")
    if path.exists():
        read_file(path)  # raises: a directory
    raise ScenarioError(f"no such file, and no bundled scenario of that name"
                        f"{suggest(name, bundled_names())}; bundled: {', '.join(bundled_names())}",
                        source=str(path_or_name))


def load_scenario(path, overrides=None) -> Scenario:
    """Load, override and validate a scenario.

    Parameters
    ----------
    path : str or Path
        A YAML file, or the name of a bundled scenario (``"paper"``).
    overrides : dict or list of str, optional
        ``{"time.dt": 0.05}``, or ``["time.dt=0.05", ...]`` as on the command
        line (values parsed as YAML).

    Returns
    -------
    Scenario

    Raises
    ------
    ScenarioError
        With the file, line and dotted path of the first problem found.
    """
    source, text = resolve(path)
    return scenario_from_text(text, source, overrides)


def scenario_from_text(text: str | bytes, source: str = "<string>", overrides=None) -> Scenario:
    """Load, override and validate a scenario given as YAML text or UTF-8 bytes (see :func:`load_scenario`)."""
    if isinstance(text, (bytes, bytearray)):
        text = decode(bytes(text), source)
    tree = load_text(text, source)
    if not isinstance(tree, dict):
        raise ScenarioError("expected a mapping of sections at the top level", source=source, line=1)
    apply_overrides(tree, overrides)
    return build(tree, source)


# -- building -----------------------------------------------------------------

def build(tree: LocatedDict, source: str) -> Scenario:
    """Validate a parsed tree and build its components (see :func:`load_scenario`)."""
    w = Where(source)
    w.keys(tree, "", SECTIONS)
    name = w.field(tree, NAME, "")
    time_node = w.mapping(tree, "time", "time")
    w.keys(time_node, "time", [p.name for p in TIME])
    dt, horizon, order = (w.field(time_node, p, "time") for p in TIME)
    if horizon < dt:
        raise w.error(time_node, "horizon", "time.horizon", f"expected at least one step "
                      f"(>= time.dt = {dt:g}), got {horizon:g}")
    agents = w.mapping(tree, "agents", "agents")
    w.keys(agents, "agents", ["count", "dim", "initial"])
    count, dim = (w.field(agents, p, "agents") for p in AGENTS)
    w.agents = (count, dim)

    dynamics, _ = w.component(tree, "dynamics", "dynamics", "dynamics")
    leader, leader_node = w.component(tree, "leader", "leader", "leaders")
    _check_dim(w, leader_node, "leader", leader, dim)
    obstacles = _list_of(w, tree, "obstacles", "obstacles", dim)
    terms, schedule, gains = _controller(w, tree)
    limits, _ = w.component(tree, "limits", "limits", "limits")
    safety = _filter(w, tree, limits, dynamics, dt)
    checks = [c for c, _ in _components(w, tree, "checks", "checks")]
    settling, settling_node = w.component(tree, "settling", "settling", "metrics")
    if not isinstance(settling, SettlingMetric):
        raise w.error(settling_node, "kind", "settling.kind", "expected a settling metric "
                      "(paper-settling, hold-band-settling or another SettlingMetric)")
    metrics = _metrics(w, tree, safety)
    positions, velocities = build_initial(w, agents, count, dim, leader)
    ratio = horizon / dt
    if not ratio <= MAX_STEPS:  # also an overflow to inf (a subnormal dt)
        raise w.error(time_node, "horizon", "time.horizon", f"expected at most {MAX_STEPS:,} steps "
                      f"(horizon / dt), got {ratio:.3g} (time.dt = {dt:g})")
    steps = int(math.floor(ratio + 1e-9))
    model = Model(dynamics, terms, schedule, leader, obstacles, limits, checks, settling, metrics,
                  positions, velocities, dt, steps, order, filter=safety)
    design = parse_design(w, tree, model, schedule.modes)
    resolve_design_targets(w, tree, model, gains, design, schedule.modes)
    objective = parse_objective(w, tree, [m.result_name for m in model.all_metrics])
    references = _references(w, tree, design)
    uncertainty = parse_uncertainty(w, tree, {v.sets for v in design.variables})
    if objective.robust is not None and uncertainty is None:
        raise w.error(tree["objective"], "robust", "objective.robust", "a robust objective needs "
                      "an uncertainty section (which fields vary, and how)")
    return Scenario(name, source, tree, model, schedule.modes, gains, design, objective,
                    references, uncertainty)


def _check_dim(w: Where, node, path, component, dim) -> None:
    for p in component.params:
        if p.kind == "vector" and p.name in node and len(node[p.name]) != dim:
            raise w.error(node, p.name, f"{path}.{p.name}", f"expected {dim} components "
                          f"(agents.dim), got {len(node[p.name])}")
        if p.kind == "vectors" and p.name in node:
            for i, item in enumerate(node[p.name]):
                if len(item) != dim:
                    raise w.error(node[p.name], i, f"{path}.{p.name}[{i}]",
                                  f"expected {dim} components (agents.dim), got {len(item)}")


def _components(w: Where, tree, key, group):
    items = w.sequence(tree, key, key, required=False)
    if items is None:
        return []
    return [w.component(items, i, f"{key}[{i}]", group) for i in range(len(items))]


def _list_of(w: Where, tree, key, group, dim):
    built = []
    for i, (component, node) in enumerate(_components(w, tree, key, group)):
        if group == "obstacles":
            center = node.get("center")
            if isinstance(center, list) and len(center) != dim:
                raise w.error(node, "center", f"{key}[{i}].center",
                              f"expected {dim} components (agents.dim), got {len(center)}")
        built.append(component)
    return built


def _metrics(w: Where, tree, safety=None):
    if "metrics" in tree:
        metrics = [m for m, _ in _components(w, tree, "metrics", "metrics")]
    else:
        from .registry import registry

        metrics = [registry().get("metrics", kind)() for kind in default_metrics()]
    names = [m.result_name for m in metrics]
    for result, kind in required_metrics().items():
        if result not in names:
            from .registry import registry

            metrics.append(registry().get("metrics", kind)())
    if safety is not None:  # what the filter did is reported whenever there is one
        from .registry import registry

        names = [m.result_name for m in metrics]
        for kind in safety.report_metrics:
            cls = registry().get("metrics", kind)
            if cls.result_name not in names:
                metrics.append(cls())
    seen = set()
    for i, metric in enumerate(metrics):
        if metric.result_name in seen or metric.result_name == "settling_time":
            raise w.error(tree.get("metrics", tree), i, f"metrics[{i}]",
                          f"metric {metric.result_name!r} is given twice (the settling "
                          f"metric is set in settling)")
        seen.add(metric.result_name)
    return metrics


def _controller(w: Where, tree):
    node = w.mapping(tree, "controller", "controller")
    w.keys(node, "controller", ["terms", "schedule", "gains", "filter"])
    terms_node = w.mapping(node, "terms", "controller.terms")
    terms = {}
    for term_id in terms_node:
        if not isinstance(term_id, str) or not term_id.isidentifier():
            raise w.error(terms_node, term_id, f"controller.terms.{term_id}",
                          "expected a term id made of letters, digits and underscores")
        terms[term_id], _ = w.component(terms_node, term_id, f"controller.terms.{term_id}", "terms")
    schedule, _ = w.component(node, "schedule", "controller.schedule", "schedules")
    gains = _gain_table(w, node, terms, schedule.modes)
    return terms, schedule, gains


def _filter(w: Where, tree, limits, dynamics, dt):
    """The safety filter of ``controller.filter`` (absent or null: none), attached to its neighbours."""
    node = tree.get("controller")
    if not isinstance(node, dict) or node.get("filter") is None:
        return None
    safety, filter_node = w.component(node, "filter", "controller.filter", "filters")
    try:
        safety.attach(limits, dynamics, dt)
    except ValueError as exc:
        message = str(exc)
        field, _, rest = message.partition(": ")
        if field in {p.name for p in safety.params} and rest:
            raise w.error(filter_node, field if field in filter_node else "kind",
                          f"controller.filter.{field}", rest) from None
        raise w.error(node, "filter", "controller.filter",
                      f"{safety.display_name()}: {message}") from None
    return safety


def _gain_table(w: Where, node, terms, modes):
    table_node = w.mapping(node, "gains", "controller.gains")
    w.keys(table_node, "controller.gains", modes)
    table = {}
    for mode in modes:
        path = f"controller.gains.{mode}"
        if mode not in table_node:
            raise w.error(table_node, mode, path, f"required gain set of mode {mode!r} is missing "
                          f"(the schedule's modes: {', '.join(modes)})")
        mode_node = w.mapping(table_node, mode, path)
        with_gains = [t for t, term in terms.items() if term.gain_params()]
        w.keys(mode_node, path, with_gains)
        table[mode] = {}
        for term_id in with_gains:
            table[mode][term_id] = _term_gains(w, mode_node, term_id, terms[term_id], f"{path}.{term_id}")
    return table


def _term_gains(w: Where, mode_node, term_id, term, path):
    declared = term.gain_params()
    if term_id not in mode_node:
        return {p.name: None for p in declared}  # must then be set by the design
    value = mode_node[term_id]
    if isinstance(value, dict):
        w.keys(value, path, [p.name for p in declared])
        return {p.name: w.field(value, p, path) if p.name in value else None for p in declared}
    if len(declared) != 1:
        raise w.error(mode_node, term_id, path, "expected a mapping of gains: "
                      + ", ".join(p.name for p in declared))
    try:
        return {declared[0].name: declared[0].check(value)}
    except ValueError as exc:
        raise w.error(mode_node, term_id, path, str(exc)) from None


def _references(w: Where, tree, design: DesignMap) -> list[dict]:
    refs = []
    label_p = Param("label", "-", "what the design vector is", REQUIRED, kind="str")
    design_p = Param("design", "-", "raw design vector", REQUIRED, kind="vector")
    for _, item, path in w.records(tree, "references", "references", ["label", "design", "published"]):
        label = w.field(item, label_p, path)
        vector = w.field(item, design_p, path)
        if len(vector) != len(design):
            raise w.error(item, "design", f"{path}.design",
                          f"expected {len(design)} values ({', '.join(design.names)}), got {len(vector)}")
        published = w.mapping(item, "published", f"{path}.published", required=False) or {}
        for key, value in published.items():
            if isinstance(value, bool) or not isinstance(value, (int, float)):
                raise w.error(published, key, f"{path}.published.{key}", f"expected a number, got {value!r}")
        refs.append({"label": label, "design": vector, "published": dict(published)})
    return refs


def _located(value: Any) -> Any:
    """Plain data as the loader's located containers, without lines (overrides then mark theirs)."""
    if isinstance(value, dict):
        return LocatedDict((k, _located(v)) for k, v in value.items())
    if isinstance(value, list):
        items = LocatedList(_located(v) for v in value)
        items.lines = [None] * len(items)
        return items
    return value


def _plain(value: Any) -> Any:
    if isinstance(value, dict):
        return {k: _plain(v) for k, v in value.items()}
    if isinstance(value, list):
        return [_plain(v) for v in value]
    return value
