"""Which of README's paper figures hang on last-bit arithmetic (issue 30's audit).

Usage::

    python benchmarks/last_bits.py [--perturbations 10] [--ga-budget 10000]

Each figure ``formation reproduce`` prints is recomputed ``--perturbations`` times with
the last bits of the paper's initial velocities perturbed (relative 1e-12, numpy seed 0):
a different CPU or library changes a simulation by about that much, so a figure that moves
here is one a reader's machine may print differently. Printed per figure: the value on the
paper's own velocities, the range over the perturbed runs, and whether it moved.
"""

from __future__ import annotations

import argparse

import numpy as np


def perturbed_overrides(count: int) -> list[list[str]]:
    """``[]`` (the paper's velocities) and ``count`` ``--set`` lists perturbing their last bits."""
    import formation

    values = np.asarray(formation.load_scenario("paper").tree["agents"]["initial"]["velocity_noise"]
                        ["values"], dtype=np.float64)
    rng = np.random.default_rng(0)
    out = [[]]
    for _ in range(count):
        bent = values * (1.0 + 1e-12 * rng.uniform(-1.0, 1.0, values.shape))
        out.append(["agents.initial.velocity_noise.values=["
                    + ", ".join(repr(float(v)) for v in bent) + "]"])
    return out


def figures(overrides: list[str], ga_budget: int) -> dict[str, float]:
    """Every figure of ``formation reproduce`` on the paper with ``overrides``."""
    import formation

    scenario = formation.load_scenario("paper", overrides=overrides)
    out = {}
    result = formation.simulate(scenario, [r["design"] for r in scenario.references])
    for i, ref in enumerate(scenario.references):
        out[f"{ref['label']}: settling time [s]"] = float(result.settling_time[i])
        out[f"{ref['label']}: closest pair [m]"] = float(result.metrics["min_agent_distance"][i])
    for method, budget in (("interior-point", 300), ("ga", ga_budget)):
        report = formation.optimize(scenario, method, budget, 0)
        best = formation.simulate(scenario, report.summary["best_design"])
        out[f"our {method} ({budget} evaluations): settling time [s]"] = float(best.settling_time[0])
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--perturbations", type=int, default=10)
    parser.add_argument("--ga-budget", type=int, default=10_000)
    args = parser.parse_args()
    runs = [figures(o, args.ga_budget) for o in perturbed_overrides(args.perturbations)]
    print(f"formation reproduce's figures, the paper's initial velocities and {args.perturbations} "
          f"perturbations of their last bits (1e-12)")
    width = max(len(name) for name in runs[0])
    for name, nominal in runs[0].items():
        values = np.array([r[name] for r in runs[1:]])
        moved = "moves" if np.any(values != nominal) else "exact"
        digits = 4 if "[m]" in name else 1
        print(f"  {name:{width}s}  {nominal:.{digits}f}  perturbed {values.min():.{digits}f} to "
              f"{values.max():.{digits}f}  {moved} (largest change {np.max(np.abs(values - nominal)):.3g})")


if __name__ == "__main__":
    main()
