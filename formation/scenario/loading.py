"""Scenarios: strict YAML in, a validated, fully built :class:`Scenario` out.

A scenario composes plug-ins by name (``kind:``), sets their parameters,
gives the gain table (one set of gains per mode of the gain schedule) and
declares the design vector. Loading checks every field; an error names
``file:line: dotted.path: what was expected``. ``--set path=value`` overrides
(``overrides`` here) are applied to the parsed tree before validation.
"""

from __future__ import annotations

import copy
import math
import os
from importlib import resources
from pathlib import Path

import numpy as np

from formation.scenario.design import DesignVariable
from formation.scenario.design_section import parse_design, resolve_design_targets
from formation.engine.numpy_engine import ORDERS, CandidateParams, Model
from formation.errors import FormationTypeError, ScenarioError
from formation.frozen import freeze
from formation.scenario.initial import build_initial
from formation.interfaces import SettlingMetric
from formation.scenario.objective import parse_objective
from formation.scenario.overrides import apply_overrides, split_path
from formation.params import REQUIRED, Param
from formation.scenario.sections import (check_dim, component_list, components, default_metrics,
                                located, parse_controller, parse_filter, parse_metrics,
                                parse_references, plain, required_metrics)
from formation.suggest import suggest
from formation.scenario.uncertainty import inline_samples, parse_uncertainty
from formation.scenario.validation import Where
from formation.yamlio import LocatedDict, decode, load_text, read_file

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
MAX_AGENTS = 4096
"""Most agents: the numpy engine's pairwise arrays grow with agents squared (4096 agents:
268 MB per candidate in 2-D); the compiled loop keeps none."""
AGENTS = (
    Param("count", "-", "number of agents", REQUIRED, kind="int", lower=1, upper=MAX_AGENTS),
    Param("dim", "-", "spatial dimension", 2, kind="int", lower=2, upper=3),
)
MAX_STEPS = 100_000_000
"""Longest run, in steps: beyond it a horizon is almost certainly a typo."""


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
        Which fields vary between draws, and how (:mod:`formation.scenario.uncertainty`).
    """

    def __init__(self, name, source, tree, model, modes, gains, design, objective, references,
                 uncertainty=None):
        self.name = name
        self.source = source
        self._tree = plain(tree)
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

    @property
    def input_files(self) -> dict[str, str]:
        """``{path: SHA-256 of its text}`` of every file the scenario read besides itself (an
        uncertainty ``samples_file``): part of a run's identity, so a resume on changed
        contents is refused."""
        return dict(self.uncertainty.files) if self.uncertainty is not None else {}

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
        tree = located(self.tree)  # so an error on an overridden value names --set, not a line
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


def require_scenario(scenario, where: str = "scenario") -> Scenario:
    """``scenario`` itself if it is a :class:`Scenario`; a name or path is loaded; anything else
    is one :class:`~formation.errors.FormationTypeError` saying what is expected."""
    if isinstance(scenario, Scenario):
        return scenario
    if isinstance(scenario, (str, os.PathLike)):
        return load_scenario(scenario)
    raise FormationTypeError(f"{where}: expected a Scenario (formation.load_scenario), a bundled "
                             f"scenario's name or a YAML file's path, got {type(scenario).__name__}")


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
    check_dim(w, leader_node, "leader", leader, dim)
    obstacles = component_list(w, tree, "obstacles", "obstacles", dim)
    terms, schedule, gains = parse_controller(w, tree)
    limits, _ = w.component(tree, "limits", "limits", "limits")
    safety = parse_filter(w, tree, limits, dynamics, dt)
    checks = [c for c, _ in components(w, tree, "checks", "checks")]
    settling, settling_node = w.component(tree, "settling", "settling", "metrics")
    if not isinstance(settling, SettlingMetric):
        raise w.error(settling_node, "kind", "settling.kind", "expected a settling metric "
                      "(paper-settling, hold-band-settling or another SettlingMetric)")
    metrics = parse_metrics(w, tree, safety)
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
    references = parse_references(w, tree, design)
    uncertainty = parse_uncertainty(w, tree, {v.sets for v in design.variables})
    if objective.robust is not None and uncertainty is None:
        raise w.error(tree["objective"], "robust", "objective.robust", "a robust objective needs "
                      "an uncertainty section (which fields vary, and how)")
    return Scenario(name, source, tree, model, schedule.modes, gains, design, objective,
                    references, uncertainty)
