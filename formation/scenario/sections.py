"""The sections of a scenario file: each parsed and checked into built components.

:func:`formation.scenario.loading.build` calls these in the file's order; every error names
``file:line: dotted.path: what was expected`` (:class:`formation.scenario.validation.Where`).
"""

from __future__ import annotations

import functools
from importlib import resources
from typing import Any

from formation.scenario.design import DesignMap
from formation.params import REQUIRED, Param
from formation.scenario.validation import Where
from formation.yamlio import LocatedDict, LocatedList, decode, load_text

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


def check_dim(w: Where, node, path, component, dim) -> None:
    """Every vector parameter of ``component`` (at ``path``) has ``dim`` components."""
    for p in component.params:
        if p.kind == "vector" and p.name in node and len(node[p.name]) != dim:
            raise w.error(node, p.name, f"{path}.{p.name}", f"expected {dim} components "
                          f"(agents.dim), got {len(node[p.name])}")
        if p.kind == "vectors" and p.name in node:
            for i, item in enumerate(node[p.name]):
                if len(item) != dim:
                    raise w.error(node[p.name], i, f"{path}.{p.name}[{i}]",
                                  f"expected {dim} components (agents.dim), got {len(item)}")


def components(w: Where, tree, key, group):
    """(component, its node) of every item of the optional list ``key``, from registry ``group``."""
    items = w.sequence(tree, key, key, required=False)
    if items is None:
        return []
    return [w.component(items, i, f"{key}[{i}]", group) for i in range(len(items))]


def component_list(w: Where, tree, key, group, dim):
    """The components of the optional list ``key``; an obstacle's ``center`` has ``dim`` values."""
    built = []
    for i, (component, node) in enumerate(components(w, tree, key, group)):
        if group == "obstacles":
            center = node.get("center")
            if isinstance(center, list) and len(center) != dim:
                raise w.error(node, "center", f"{key}[{i}].center",
                              f"expected {dim} components (agents.dim), got {len(center)}")
        built.append(component)
    return built


def parse_metrics(w: Where, tree, safety=None):
    """The metrics: ``metrics:`` (else the bundled defaults), the required ones and, with a
    safety filter, the ones it reports, each result name once."""
    if "metrics" in tree:
        metrics = [m for m, _ in components(w, tree, "metrics", "metrics")]
    else:
        from formation.registry import registry

        metrics = [registry().get("metrics", kind)() for kind in default_metrics()]
    names = [m.result_name for m in metrics]
    for result, kind in required_metrics().items():
        if result not in names:
            from formation.registry import registry

            metrics.append(registry().get("metrics", kind)())
    if safety is not None:  # what the filter did is reported whenever there is one
        from formation.registry import registry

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


def parse_controller(w: Where, tree):
    """``controller``: (terms by id, the gain schedule, the gain table by mode and term)."""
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
    gains = gain_table(w, node, terms, schedule.modes)
    return terms, schedule, gains


def parse_filter(w: Where, tree, limits, dynamics, dt):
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


def gain_table(w: Where, node, terms, modes):
    """``controller.gains``: mode -> term id -> gain name -> value (None: set by the design)."""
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
            table[mode][term_id] = term_gains(w, mode_node, term_id, terms[term_id], f"{path}.{term_id}")
    return table


def term_gains(w: Where, mode_node, term_id, term, path):
    """One term's gains in one mode: a mapping of its gains, or a number for a term with one."""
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


def parse_references(w: Where, tree, design: DesignMap) -> list[dict]:
    """``references``: labelled design vectors of the design's length, with published figures."""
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


def located(value: Any) -> Any:
    """Plain data as the loader's located containers, without lines (overrides then mark theirs)."""
    if isinstance(value, dict):
        return LocatedDict((k, located(v)) for k, v in value.items())
    if isinstance(value, list):
        items = LocatedList(located(v) for v in value)
        items.lines = [None] * len(items)
        return items
    return value


def plain(value: Any) -> Any:
    """Located containers back as plain dicts and lists."""
    if isinstance(value, dict):
        return {k: plain(v) for k, v in value.items()}
    if isinstance(value, list):
        return [plain(v) for v in value]
    return value
