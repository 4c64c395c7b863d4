"""Issue 30's protocol: does the interior point reach the paper's 34.0 s, from many starts?

Usage::

    python benchmarks/smooth_objective.py [--budget 300] [--starts 10] [--rel-steps 1e-3 1e-4 1e-5]
                                          [--velocity-bits]

From the paper's initial point and ``--starts`` points perturbed uniformly by up to +-2 %
per coordinate (numpy seed 0), the interior point (300 evaluations) minimises

* ``staircase``: the paper's settling time with the paper's (MATLAB) forward-difference
  steps, as ``formation reproduce`` runs it;
* ``interpolated, rel R``: ``interpolated_settling_time`` (plugins/smooth_settling.py, the
  band crossings located between samples) with forward-difference steps ``R * max(|x|, 1)``.

Printed per objective: the reported (staircase) settling time of each run's best design,
and how many runs end at or below 34.0 s. ``--velocity-bits`` perturbs the last bits of the
paper's initial velocities instead of the starting point (relative 1e-12, numpy seed 0; the
paper's initial point), the issue's second check.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

PUBLISHED = 34.0
SMOOTH = ["metrics=[{kind: interpolated-settling}]", "objective.metric=interpolated_settling_time"]


def starts(scenario, count: int) -> list[np.ndarray]:
    """The paper's initial point and ``count`` points within +-2 % of it (numpy seed 0)."""
    x0 = np.asarray(scenario.design.initial, dtype=np.float64)
    rng = np.random.default_rng(0)
    return [x0] + [x0 * (1.0 + rng.uniform(-0.02, 0.02, x0.shape)) for _ in range(count)]


def velocity_bits(count: int) -> list[str | None]:
    """``None`` (the paper's velocities) and ``count`` ``--set`` values perturbing their last bits."""
    import formation

    values = np.asarray(formation.load_scenario("paper").tree["agents"]["initial"]["velocity_noise"]
                        ["values"], dtype=np.float64)
    rng = np.random.default_rng(0)
    out: list[str | None] = [None]
    for _ in range(count):
        bent = values * (1.0 + 1e-12 * rng.uniform(-1.0, 1.0, values.shape))
        out.append("agents.initial.velocity_noise.values=[" + ", ".join(repr(float(v)) for v in bent) + "]")
    return out


def run(overrides, x0, options, budget) -> float:
    """The reported settling time of the interior point's best design."""
    import formation

    design = [f"design[{i}].initial={float(v)!r}" for i, v in enumerate(x0)] if x0 is not None else []
    scenario = formation.load_scenario("paper", overrides=[*overrides, *design])
    report = formation.optimize(scenario, "interior-point", budget, 0, options)
    best = report.summary["best_design"]
    reported = formation.simulate(formation.load_scenario("paper", overrides=[
        o for o in overrides if o.startswith("agents.")]), best)
    return float(reported.settling_time[0])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--budget", type=int, default=300)
    parser.add_argument("--starts", type=int, default=10)
    parser.add_argument("--rel-steps", type=float, nargs="+", default=[1e-3, 1e-4, 1e-5])
    parser.add_argument("--velocity-bits", action="store_true")
    args = parser.parse_args()
    import formation

    scenario = formation.load_scenario("paper")
    if args.velocity_bits:
        cases = [([v] if v else [], None) for v in velocity_bits(args.starts)]
        what = "the paper's initial point, initial velocities' last bits perturbed (1e-12)"
    else:
        cases = [([], x0) for x0 in starts(scenario, args.starts)]
        what = "the paper's initial point and points within +-2 % of it"
    print(f"interior point, {args.budget} evaluations, {len(cases)} runs: {what}")
    objectives = [("staircase (MATLAB steps)", [], None)]
    objectives += [(f"interpolated, rel {r:g}", SMOOTH, {"rel_step": [r]}) for r in args.rel_steps]
    for label, extra, options in objectives:
        start = time.perf_counter()
        reported = [run([*extra, *overrides], x0, options, args.budget) for overrides, x0 in cases]
        hits = sum(1 for t in reported if t <= PUBLISHED + 1e-9)
        text = " ".join("-" if np.isnan(t) else f"{t:.1f}" for t in reported)
        print(f"  {label:26s} {hits:2d}/{len(cases)} at or below {PUBLISHED} s   [{text}]   "
              f"({time.perf_counter() - start:.0f} s)")


if __name__ == "__main__":
    main()
