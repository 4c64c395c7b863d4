"""The scenario's ``design`` section: design variables, their targets, and the gains they set.

Builds a :class:`~formation.scenario.design.DesignMap` from the YAML list and checks
each entry against the declaration of the parameter it sets; then fills the
gain table and tunable parameters from the design's initial point (a value
written in the file must agree with it, so a file never says two things).
"""

from __future__ import annotations

import math
import re

from formation.scenario.design import DesignMap, DesignVariable, Target
from formation.engine.numpy_engine import Model
from formation.params import REQUIRED, Param
from formation.suggest import suggest
from formation.scenario.validation import Where

DESIGN = (
    Param("name", "-", "short name of the design variable", REQUIRED, kind="str"),
    Param("sets", "-", "dotted path of the gain or parameter it sets", REQUIRED, kind="str"),
    Param("scale", "-", "effective value = scale * raw value", 1.0, lower=0.0, lower_open=True),
    Param("lower", "-", "lower bound (raw)", REQUIRED),
    Param("upper", "-", "upper bound (raw)", REQUIRED),
    Param("initial", "-", "initial value (raw)", REQUIRED),
    Param("fd_step", "-", "relative forward-difference step for gradient methods, "
          "h = fd_step * max(|x|, 1)", None, lower=0.0, lower_open=True, optional=True),
)


def parse_design(w: Where, tree, model: Model, modes) -> DesignMap:
    variables, names = [], set()
    for _, item, path in w.records(tree, "design", "design", [p.name for p in DESIGN]):
        name, sets, scale, lower, upper, initial, fd_step = (w.field(item, p, path) for p in DESIGN)
        if name in names:
            raise w.error(item, "name", f"{path}.name", f"design variable {name!r} is declared twice")
        names.add(name)
        target = _target(w, item, f"{path}.sets", sets, model, modes)
        if not lower <= upper:
            raise w.error(item, "upper", f"{path}.upper", f"expected >= lower ({lower:g}), got {upper:g}")
        if not lower <= initial <= upper:
            raise w.error(item, "initial", f"{path}.initial",
                          f"expected within [{lower:g}, {upper:g}], got {initial:g}")
        for bound in ("lower", "upper"):
            try:
                target.param.check(item[bound] * scale)
            except ValueError:
                raise w.error(item, bound, f"{path}.{bound}", f"{sets} must be "
                              f"{target.param.interval()} after scaling by {scale:g}") from None
        variables.append(DesignVariable(name, sets, scale, lower, upper, initial, target, fd_step))
    return DesignMap(variables)


def _target(w: Where, item, path, sets, model: Model, modes) -> Target:
    parts = sets.split(".")
    terms = model.terms

    def fail(message):
        return w.error(item, "sets", path, message)

    if parts[:2] == ["controller", "gains"] and len(parts) in (4, 5):
        mode, term_id = parts[2], parts[3]
        if mode not in modes:
            raise fail(f"unknown mode {mode!r}{suggest(mode, modes)}; modes: {', '.join(modes)}")
        if term_id not in terms:
            raise fail(f"unknown term {term_id!r}{suggest(term_id, terms)}; terms: {', '.join(terms)}")
        declared = {p.name: p for p in terms[term_id].gain_params()}
        if len(parts) == 4 and len(declared) != 1:
            raise fail(f"term {term_id!r} has several gains; add one of: {', '.join(declared)}")
        gain = parts[4] if len(parts) == 5 else next(iter(declared))
        if gain not in declared:
            raise fail(f"unknown gain {gain!r} of {term_id}{suggest(gain, declared)}")
        return Target("gains", gain, declared[gain], term=term_id, mode=modes.index(mode))
    if parts[:2] == ["controller", "schedule"] and len(parts) == 3:
        return _tunable_target(fail, model.schedule, "schedule", parts[2])
    if parts[:2] == ["controller", "terms"] and len(parts) == 4:
        if parts[2] not in terms:
            raise fail(f"unknown term {parts[2]!r}{suggest(parts[2], terms)}")
        return _tunable_target(fail, terms[parts[2]], f"terms.{parts[2]}", parts[3])
    if parts[:2] == ["controller", "filter"] and len(parts) == 3:
        if getattr(model, "filter", None) is None:
            raise fail("the scenario has no controller.filter")
        return _tunable_target(fail, model.filter, "filter", parts[2])
    if parts[0] == "settling" and len(parts) == 2:
        return _tunable_target(fail, model.settling, "metrics.settling_time", parts[1])
    if parts[0] == "dynamics" and len(parts) == 2:
        if getattr(model, "filter", None) is not None:
            raise fail("the safety filter (controller.filter) reads the dynamics once, when the "
                       "scenario is built: a design may not set them in a scenario with a filter")
        return _tunable_target(fail, model.dynamics, "dynamics", parts[1])
    obstacle = _OBSTACLE.fullmatch(sets)
    if obstacle is not None:
        index, name = int(obstacle.group(1)), obstacle.group(2)
        count = len(model.obstacles)
        if index >= count:
            have = f"obstacles[0] to obstacles[{count - 1}]" if count else "none"
            raise fail(f"no obstacle {index}: the scenario has {count} ({have})")
        return _tunable_target(fail, model.obstacles[index], f"obstacles[{index}]", name)
    raise fail("expected controller.gains.MODE.TERM[.GAIN], controller.schedule.PARAM, "
               "controller.terms.TERM.PARAM, controller.filter.PARAM, settling.PARAM, "
               "dynamics.PARAM or obstacles[I].PARAM")


#: ``obstacles[I].PARAM``
_OBSTACLE = re.compile(r"obstacles\[(\d+)\]\.(\w+)")


def _tunable_target(fail, component, key, name) -> Target:
    tunable = {p.name: p for p in component.tunable_params()}
    if name not in tunable:
        have = ", ".join(tunable) or "none"
        raise fail(f"{name!r} is not a tunable parameter of {component.display_name()}"
                   f"{suggest(name, tunable)}; tunable: {have}")
    return Target(key, name, tunable[name])


def resolve_design_targets(w: Where, tree, model, gains, design: DesignMap, modes) -> None:
    """Fill gains the design sets; a gain written in the table must agree with the design.

    A gain set by a design variable may be omitted from ``controller.gains``
    (its value is then ``scale * initial``); one that is written must equal
    that value, so a file never says two things. Every other gain is required.
    """
    table_node = tree["controller"]["gains"]
    for var in design.variables:
        t = var.target
        if t.component != "gains":
            _resolve_tunable(w, tree, model, var)
            continue
        mode = modes[t.mode]
        value = var.scale * var.initial
        written = gains[mode][t.term][t.name]
        if written is None:
            gains[mode][t.term][t.name] = value
        elif not math.isclose(written, value, rel_tol=1e-12, abs_tol=1e-300):
            raise w.error(table_node[mode], t.term, f"controller.gains.{mode}.{t.term}",
                          f"design variable {var.name} sets this gain to {var.scale:g} x "
                          f"{var.initial:g} = {value:g}; omit it here or write that value, got {written:g}")
    for mode in modes:
        for term_id, values in gains[mode].items():
            for gain, value in values.items():
                if value is None:
                    what = "gain" if len(values) == 1 else f"gain {gain!r}"
                    raise w.error(table_node[mode], term_id, f"controller.gains.{mode}.{term_id}",
                                  f"the {mode} {what} of term {term_id!r} is missing: give it here "
                                  f"or set it by a design variable")


def _resolve_tunable(w: Where, tree, model: Model, var: DesignVariable) -> None:
    """A parameter the design sets takes the design's initial value; a written one must agree."""
    key, name = var.target.component, var.target.name
    if key == "schedule":
        component, node = model.schedule, tree["controller"]["schedule"]
    elif key.startswith("terms."):
        term_id = key[len("terms."):]
        component, node = model.terms[term_id], tree["controller"]["terms"][term_id]
    elif key == "filter":
        component, node = model.filter, tree["controller"]["filter"]
    elif key == "dynamics":
        component, node = model.dynamics, tree["dynamics"]
    elif key.startswith("obstacles["):
        index = int(key[len("obstacles["):-1])
        component, node = model.obstacles[index], tree["obstacles"][index]
    else:
        component, node = model.settling, tree["settling"]
    value = var.scale * var.initial
    if isinstance(node, dict) and name in node and not math.isclose(
            float(node[name]), value, rel_tol=1e-12, abs_tol=1e-300):
        raise w.error(node, name, var.sets, f"design variable {var.name} sets this to "
                      f"{var.scale:g} x {var.initial:g} = {value:g}; omit it here or write that "
                      f"value, got {node[name]:g}")
    setattr(component, name, value)


