"""An Olfati-Saber flock of many agents: the numpy engine against the compiled loop.

Usage::

    python benchmarks/flock.py [--agents 150] [--candidates 16] [--horizon 20]

``olfati-vs-paper`` (α, β and γ terms, spacing d = 7 m, range r = 1.2 d) with
its four agents replaced by ``--agents`` on a square grid 7 m apart round the
leader (which starts far enough back for the grid to clear the obstacle), seeded
velocity noise, ``--candidates`` random designs of the
scenario's design space, ``--horizon`` seconds. Printed: the numpy engine's
wall time, the compiled loop's first result (compile or cache load included)
and its warm run (best of three), their ratio, and whether the two engines'
metrics agree bit for bit. Wall times move with the machine and its load.
"""

from __future__ import annotations

import argparse
import time

import numpy as np


def flock_overrides(agents: int, spacing: float = 7.0) -> list[str]:
    """``agents`` on a square grid ``spacing`` apart centred on the leader, velocity noise
    of the scenario's scale from numpy seed 0."""
    side = int(np.ceil(np.sqrt(agents)))
    cells = [(i, j) for i in range(side) for j in range(side)][:agents]
    centre = (side - 1) / 2.0
    positions = ", ".join(f"[{spacing * (i - centre):.3f}, {spacing * (j - centre):.3f}]"
                          for i, j in cells)
    noise = ", ".join(f"{v:.6f}" for v in np.random.default_rng(0).standard_normal(2 * agents))
    return [f"agents.count={agents}", f"agents.initial.positions=[{positions}]",
            f"agents.initial.velocity_noise.values=[{noise}]",
            f"leader.start=[{-50.0 - spacing * side:.1f}, {-50.0 - spacing * side:.1f}]"]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--agents", type=int, default=150)
    parser.add_argument("--candidates", type=int, default=16)
    parser.add_argument("--horizon", type=float, default=20.0)
    args = parser.parse_args()

    import formation
    from formation.engine import fast
    from formation.engine.numpy_engine import run

    scenario = formation.load_scenario(
        "olfati-vs-paper", overrides=[*flock_overrides(args.agents), f"time.horizon={args.horizon}"])
    rng = np.random.default_rng(1)
    lower, upper = np.asarray(scenario.design.lower), np.asarray(scenario.design.upper)
    designs = lower + (upper - lower) * rng.uniform(size=(args.candidates, len(lower)))
    params = scenario.candidate_params(designs)
    model = scenario.model

    start = time.perf_counter()
    reference = run(model, params)
    numpy_wall = time.perf_counter() - start
    start = time.perf_counter()
    first = fast.run(model, params)
    first_wall = time.perf_counter() - start
    warm = []
    for _ in range(3):
        start = time.perf_counter()
        fast.run(model, params)
        warm.append(time.perf_counter() - start)
    identical = all(np.array_equal(reference.metrics[name], first.metrics[name], equal_nan=True)
                    for name in reference.metrics) and list(reference.failure) == list(first.failure)
    steps = int(np.sum(reference.steps))
    print(f"Olfati-Saber flock: {args.agents} agents, {args.candidates} candidates, "
          f"{args.horizon:g} s horizon ({steps} candidate-steps)")
    print(f"  numpy engine            {numpy_wall:8.2f} s  ({numpy_wall / args.candidates:.2f} s a candidate)")
    print(f"  compiled, first result  {first_wall:8.2f} s  (compile or cache load included)")
    print(f"  compiled, warm          {min(warm):8.2f} s  (best of 3; "
          f"{1e6 * min(warm) / max(steps, 1) / args.agents:.3f} us per agent-step)")
    print(f"  numpy / compiled warm   {numpy_wall / min(warm):8.1f}x")
    print(f"  metrics bit-identical   {identical}")


if __name__ == "__main__":
    main()
