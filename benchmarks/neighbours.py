"""Range-limited against all-to-all: the cost per agent-step as the swarm grows at a fixed density.

Usage::

    python benchmarks/neighbours.py [--agents 64 256 1024] [--reach 4.5] [--horizon 10]

The paper's composition with ``N`` agents on a square grid 3 m apart, each holding its
slot next to the leader (``leader-offset-spring``), the two inter-agent terms either
all-to-all (the paper's) or limited to ``--reach`` metres (4.5 m: the 8 grid neighbours),
settling judged on the agents' lag behind the leader (``hold-band-settling`` with
``velocity_error: leader``: the paper's error sums over every pair, O(A^2) a step);
a range-limited term visits only the agents of the cells round each agent once the swarm
has ``CELL_LIST_MIN_AGENTS`` or more (:mod:`formation.kernels.neighbours`). Printed per
size and mode: the warm compiled cost per candidate-step and per agent-step (4 designs,
one thread, best of three, compile excluded) and the per-agent-step ratio to the
smallest size. Wall times move with the machine and its load; the ratios much less.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

SPACING = 3.0
"""Metres between grid neighbours."""


def ranged_overrides(agents: int, reach: float | None) -> list[str]:
    """``--set`` values: ``agents`` on a square grid centred on the leader, each with its slot
    there, velocity noise of the paper's scale (numpy seed 0), inter-agent terms limited to
    ``reach`` (none: all-to-all), the paper's cylinder moved clear of the grid's path."""
    side = int(np.ceil(np.sqrt(agents)))
    centre = (side - 1) / 2.0
    cells = [(i, j) for i in range(side) for j in range(side)][:agents]
    slots = [[SPACING * (i - centre), SPACING * (j - centre)] for i, j in cells]
    text = ", ".join(f"[{x:.3f}, {y:.3f}]" for x, y in slots)
    noise = ", ".join(f"{v:.6f}" for v in np.random.default_rng(0).standard_normal(2 * agents))
    limit = "null" if reach is None else f"{reach:g}"
    return [f"agents.count={agents}", f"agents.initial.positions=[{text}]",
            f"agents.initial.velocity_noise.values=[{noise}]",
            f"controller.terms.leader_spring={{kind: leader-offset-spring, offsets: [{text}]}}",
            f"controller.terms.inter_agent_repulsion.interaction_range={limit}",
            f"controller.terms.inter_agent_velocity.interaction_range={limit}",
            "obstacles=[{kind: circle, center: [400.0, -400.0], radius: 20.0}]",
            "settling={kind: hold-band-settling, velocity_error: leader, tolerance: 0.5}"]


def measure(agents: int, reach: float | None, horizon: float) -> dict:
    import formation
    from formation.engine import fast

    scenario = formation.load_scenario("paper", overrides=[*ranged_overrides(agents, reach),
                                                           f"time.horizon={horizon}"])
    designs = scenario.design.as_batch([[24.0777, 0.0021, 66.2946, 16.8299, 22.0434, 50.8013]] * 4)
    params = scenario.candidate_params(designs)
    start = time.perf_counter()
    outcome = fast.run(scenario.model, params, threads=1)
    first = time.perf_counter() - start
    best = min(_timed(fast.run, scenario.model, params) for _ in range(3))
    steps = int(np.sum(outcome.steps))
    return {"agents": agents, "reach": reach, "first": first, "warm": best, "steps": steps,
            "per_step_us": 1e6 * best / steps, "per_agent_step_ns": 1e9 * best / steps / agents}


def _timed(run, model, params) -> float:
    start = time.perf_counter()
    run(model, params, threads=1)
    return time.perf_counter() - start


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--agents", type=int, nargs="+", default=[64, 256, 1024])
    parser.add_argument("--reach", type=float, default=4.5)
    parser.add_argument("--horizon", type=float, default=10.0)
    args = parser.parse_args()
    import os

    print(f"paper composition, agents on a {SPACING:g} m grid, {args.horizon:g} s, 4 designs, one "
          f"thread, warm (best of 3); load average {os.getloadavg()[0]:.2f}")
    print(f"{'mode':>12} {'agents':>7} {'cand-steps':>10} {'first [s]':>10} "
          f"{'per cand-step [us]':>19} {'per agent-step [ns]':>20} {'vs smallest':>12}")
    for reach in (None, args.reach):
        rows = [measure(n, reach, args.horizon) for n in args.agents]
        base = rows[0]["per_agent_step_ns"]
        label = "all-to-all" if reach is None else f"range {reach:g} m"
        for row in rows:
            print(f"{label:>12} {row['agents']:7d} {row['steps']:10d} {row['first']:10.2f} "
                  f"{row['per_step_us']:19.1f} {row['per_agent_step_ns']:20.1f} "
                  f"{row['per_agent_step_ns'] / base:11.2f}x")


if __name__ == "__main__":
    main()
