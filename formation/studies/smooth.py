"""A settling objective gradients can follow, for the gradient-based optimisers (issue 30).

The paper's settling time (``paper-settling``) moves in whole 0.1 s steps, so a
finite-difference gradient of it is zero or a cliff and follows last-bit differences of
the simulation: from the paper's initial point our interior point reaches 41.7 s on one
machine and 33.7 s on another. With ``objective.smooth: auto`` (the default) a study run
by an optimiser that declares ``gradient_based`` minimises ``interpolated_settling_time``
instead (the metric plug-in ``interpolated-settling``: the same count with the band
crossings located between samples, continuous in the design), with forward-difference
steps of :data:`SMOOTH_REL_STEP` times ``max(|x|, 1)`` unless the study gives
``rel_step``. Every table still reports the scenario's own ``settling_time``, measured in
the same simulations. ``objective.smooth: off`` keeps the paper's run (the staircase and
the design's ``fd_step``: MATLAB's steps in ``paper.yaml``). Robust studies are left as
they are.

``python benchmarks/smooth_objective.py`` measures it: from the paper's initial point and
10 points within +-2 %, 300 evaluations, the staircase reaches 34.0 s or less in 0 of 11
runs, the interpolated objective with steps 1e-4 in 11 of 11 (1e-3: 8 of 11; 1e-5: 11).
"""

from __future__ import annotations

import copy

SMOOTH_METRIC = "interpolated_settling_time"
"""The result name minimised in place of ``settling_time``."""

SMOOTH_KIND = "interpolated-settling"
"""The metric plug-in that measures it."""

SMOOTH_REL_STEP = 1e-4
"""Relative forward-difference step on the interpolated objective (measured: see above)."""


def _metrics_with_interpolated(tree: dict) -> list:
    """The tree's metrics (the defaults if it lists none) with ``interpolated-settling`` at
    the settling metric's tolerance appended unless there."""
    from formation.scenario.sections import default_metrics

    metrics = tree.get("metrics")
    if metrics is None:
        metrics = [{"kind": kind} for kind in default_metrics()]
    if not any(m == SMOOTH_KIND or (isinstance(m, dict) and m.get("kind") == SMOOTH_KIND)
               for m in metrics):
        tolerance = (tree.get("settling") or {}).get("tolerance", 0.05)
        metrics = [*metrics, {"kind": SMOOTH_KIND, "tolerance": tolerance}]
    return metrics


def with_interpolated_metric(scenario):
    """``scenario`` measuring ``interpolated_settling_time`` too (its objective unchanged), if
    its settling metric is ``paper-settling``; else ``scenario``. A study that runs gradient
    and other methods on it compiles one step loop, not two."""
    from formation.scenario.loading import build

    if (scenario.tree.get("settling") or {}).get("kind") != "paper-settling":
        return scenario
    tree = copy.deepcopy(scenario.tree)
    metrics = _metrics_with_interpolated(tree)
    if metrics == tree.get("metrics"):
        return scenario
    tree["metrics"] = metrics
    return build(tree, scenario.source)


def smooth_study(scenario, optimiser_class, options: dict, spec) -> tuple[object, dict, bool]:
    """``(scenario, options, smoothed)``: the scenario and options a study should run.

    Smoothed only for a ``gradient_based`` optimiser on a scenario whose objective is the
    ``settling_time`` of a ``paper-settling`` metric, not robust, with ``objective.smooth``
    ``auto``; otherwise ``scenario`` and ``options`` as given.
    """
    from formation.scenario.loading import build

    tree = scenario.tree
    settling = tree.get("settling") or {}
    if (not getattr(optimiser_class, "gradient_based", False) or spec.robust is not None
            or spec.smooth != "auto" or spec.metric != "settling_time"
            or settling.get("kind") != "paper-settling"):
        return scenario, options, False
    smooth_tree = copy.deepcopy(tree)
    smooth_tree["metrics"] = _metrics_with_interpolated(smooth_tree)
    smooth_tree.setdefault("objective", {})
    smooth_tree["objective"] = {**(smooth_tree["objective"] or {}), "metric": SMOOTH_METRIC}
    options = dict(options)
    options.setdefault("rel_step", [SMOOTH_REL_STEP])
    return build(smooth_tree, scenario.source), options, True
