"""One name per metric: the result names, and the aliases accepted for them on input.

A metric's *result name* (``settling_time``, ``min_agent_distance``,
``min_obstacle_distance``, ``avoidance_agent_distance``, ...) is its one
name in every output: JSON keys, CSV columns, plot labels, the Pareto
front's objectives. On input (``--objectives``, ``--constraint``,
``--metric``, ``--log``, the scenario's ``objective`` section) a few other
names are accepted and turned into the result name:

* the aliases of :data:`ALIASES` (``obstacle_clearance`` and ``clearance``
  for ``min_obstacle_distance``, ...);
* dashes for underscores, so a metric plug-in's kind reads as its result
  (``min-agent-distance``, ``min-obstacle-clearance``, ``settling-time``).
"""

from __future__ import annotations

from formation.errors import MetricNameError

ALIASES = {
    "obstacle_clearance": "min_obstacle_distance",
    "clearance": "min_obstacle_distance",
    "min_obstacle_clearance": "min_obstacle_distance",   # the plug-in min-obstacle-clearance
    "obstacle_distance": "min_obstacle_distance",
    "agent_distance": "min_agent_distance",
    "separation": "min_agent_distance",
    "min_separation": "min_agent_distance",
    "effort": "control_effort",
    "settling": "settling_time",
}
"""Alias -> result name, for names written with underscores (dashes are read as underscores)."""


def canonical(name: str, known=()) -> str:
    """The result name ``name`` stands for (``name`` itself if it is no alias).

    Parameters
    ----------
    name : str
        A result name, an alias of :data:`ALIASES`, or either with dashes.
    known : iterable of str, optional
        Result names the scenario computes; one of them is returned unchanged.

    Returns
    -------
    str

    Examples
    --------
    >>> canonical("obstacle_clearance")
    'min_obstacle_distance'
    >>> canonical("min-obstacle-clearance")
    'min_obstacle_distance'
    """
    text = str(name).strip()
    if text in known:
        return text
    underscored = text.replace("-", "_")
    return ALIASES.get(underscored, underscored)


def resolve(name: str, known) -> str | None:
    """The result name of ``name`` if it is among ``known``, else ``None``."""
    known = list(known)
    metric = canonical(name, known)
    return metric if metric in known else None


def unknown(name: str, known) -> str:
    """``unknown metric 'x' (did you mean 'y'?); this scenario computes: a, b``."""
    from formation.suggest import suggest

    known = list(known)
    aliases = [alias for alias, target in ALIASES.items() if target in known]
    return (f"unknown metric {name!r}{suggest(name, known + aliases)}; "
            f"this scenario computes: {', '.join(known)}")


def resolve_metric(scenario, name: str, option: str = "--metric", error=MetricNameError) -> str:
    """The result name of metric ``name`` (an alias allowed) if ``scenario`` computes it.

    Parameters
    ----------
    scenario : Scenario
    name : str
        As given on input.
    option : str
        The option or field named in the error, e.g. ``"--constraint"``.
    error : type, optional
        The exception raised (a :class:`~formation.errors.FormationError`).

    Raises
    ------
    MetricNameError
        (or ``error``) ``--option: unknown metric 'x' (did you mean ...); this scenario computes: ...``.
    """
    known = [m.result_name for m in scenario.model.all_metrics]
    metric = resolve(name, known)
    if metric is None:
        raise error(f"{option}: {unknown(name, known)}")
    return metric
