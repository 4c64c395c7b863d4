"""Compiled step cost of the vehicle dynamics against the double integrator, on the paper.

Flies the same random design vectors (uniform within the scenario's design bounds,
seeded) on the compiled backend with the scenario's dynamics replaced by each of the
given ones (``dynamics={kind: NAME}``, as ``--set`` would), and reports the wall time per
agent-step (one agent advanced by one step, the whole step loop: terms, schedule, limits,
dynamics, checks and metrics) and its ratio to the double integrator's, measured in the
same run. The dynamics are timed in turns, each round once each, and each keeps its
fastest round, so a load that comes and goes on a shared machine weighs on all alike.

The vehicles fly different trajectories: on the paper as it stands some settle sooner and
some collide, so each dynamics runs a different number of steps with a different batch
left after compaction (and, in a batch, threads left idle). ``--length fixed`` (the
default) therefore flies every candidate the same number of steps: the separation check at
0 m, no clearance check (a fixed wing that cannot turn tightly enough flies through the
obstacle instead of stopping there), a settling tolerance no run reaches and a horizon of
``--horizon`` s; the loop is the paper's but for the clearance check. ``--length paper``
times the paper as it stands.

Usage::

    python benchmarks/vehicle_step_cost.py [--dynamics double-integrator,unicycle,quadrotor]
                                           [--batches 1,64] [--designs 16] [--rounds 5]
                                           [--seed 0] [--scenario paper]
                                           [--length fixed|paper] [--horizon 200]

The first named dynamics is the reference of the ratios.
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path

import numpy as np

import formation
from formation.engine.backends import choose

sys.path.insert(0, str(Path(__file__).resolve().parent))
from sim_rate import table  # noqa: E402  (beside this file: one table layout for the rate benchmarks)

DEFAULT_DYNAMICS = "double-integrator,unicycle,quadrotor,first-order-lag"


def fixed_length(horizon: float) -> list[str]:
    """``--set`` overrides that fly every candidate of the paper ``horizon`` s: the
    separation check at 0 m, no clearance check, a settling tolerance no run reaches."""
    return [f"time.horizon={horizon!r}",
            "checks=[{kind: agent-separation, min_distance: 0.0}, {kind: finite-state}]",
            "settling.tolerance=1.0e-300"]


def parse_list(text: str) -> list[str]:
    names = [part.strip() for part in text.split(",") if part.strip()]
    if not names:
        raise argparse.ArgumentTypeError(f"expected comma-separated names, got {text!r}")
    return names


def parse_batches(text: str) -> list[int]:
    try:
        sizes = [int(part) for part in text.split(",") if part.strip()]
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected sizes like 1,64, got {text!r}") from None
    if not sizes or any(b < 1 for b in sizes):
        raise argparse.ArgumentTypeError(f"expected positive sizes like 1,64, got {text!r}")
    return sizes


def run_batches(scenario, designs: np.ndarray, batch: int) -> tuple[float, int]:
    """Wall time and candidate-steps of the compiled runs of ``designs`` in chunks of ``batch``
    (what :func:`formation.simulate` runs, without packaging the results)."""
    engine = choose(scenario.model, "compiled")
    steps = 0
    start = time.perf_counter()
    for i in range(0, len(designs), batch):
        params = scenario.candidate_params(scenario.design.as_batch(designs[i:i + batch]))
        steps += int(engine.run(scenario.model, params).steps.sum())
    return time.perf_counter() - start, steps


def measure(scenarios: dict, designs: np.ndarray, batches: list[int], rounds: int) -> list[dict]:
    """Per dynamics and batch size: the fastest round's time, its steps and the cost per
    agent-step; rounds go through every dynamics in turn."""
    best: dict = {}
    for _ in range(rounds):
        for batch in batches:
            for name, scenario in scenarios.items():
                seconds, steps = run_batches(scenario, designs, batch)
                key = (name, batch)
                if key not in best or seconds < best[key][0]:
                    best[key] = (seconds, steps)
    rows = []
    for batch in batches:
        for name, scenario in scenarios.items():
            seconds, steps = best[(name, batch)]
            agent_steps = steps * scenario.agents
            rows.append({"dynamics": name, "batch": batch, "time": seconds, "steps": steps,
                         "ns_per_agent_step": seconds / agent_steps * 1e9})
    reference = {r["batch"]: r["ns_per_agent_step"] for r in rows
                 if r["dynamics"] == next(iter(scenarios))}
    for row in rows:
        row["ratio"] = row["ns_per_agent_step"] / reference[row["batch"]]
    return rows


COLUMNS = [("dynamics", "dynamics", "{}"), ("batch", "batch", "{:d}"),
           ("time", "time [s]", "{:.3f}"), ("steps", "cand-steps", "{:d}"),
           ("ns_per_agent_step", "ns/agent-step", "{:.1f}"), ("ratio", "vs reference", "{:.2f}x")]


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--dynamics", type=parse_list, default=parse_list(DEFAULT_DYNAMICS),
                        help=f"comma-separated dynamics kinds, the reference first "
                             f"(default: {DEFAULT_DYNAMICS})")
    parser.add_argument("--batches", type=parse_batches, default=[1, 64],
                        help="comma-separated batch sizes (default: 1,64)")
    parser.add_argument("--designs", type=int, default=16,
                        help="designs flown per batch size, rounded up to whole batches "
                             "(default: 16)")
    parser.add_argument("--rounds", type=int, default=5,
                        help="rounds over every dynamics; the fastest counts (default: 5)")
    parser.add_argument("--seed", type=int, default=0, help="seed of the designs (default: 0)")
    parser.add_argument("--scenario", default="paper",
                        help="scenario file or bundled name (default: paper)")
    parser.add_argument("--length", choices=("fixed", "paper"), default="fixed",
                        help="fixed: every candidate flies --horizon s (default); paper: "
                             "the scenario as it stands")
    parser.add_argument("--horizon", type=float, default=200.0,
                        help="simulated time of --length fixed, s (default: 200)")
    args = parser.parse_args(argv)
    if args.designs < 1 or args.rounds < 1 or args.horizon <= 0:
        parser.error("--designs and --rounds must be at least 1, --horizon above 0")

    fixed = fixed_length(args.horizon) if args.length == "fixed" else []
    scenarios = {name: formation.load_scenario(
        args.scenario, overrides=[f"dynamics={{kind: {name}}}", *fixed])
        for name in args.dynamics}
    first = next(iter(scenarios.values()))
    count = max(b * math.ceil(args.designs / b) for b in args.batches)
    rng = np.random.default_rng(args.seed)
    designs = rng.uniform(first.design.lower, first.design.upper, size=(count, len(first.design)))
    from formation.engine import fast

    print(f"scenario {first.source}: {first.agents} agents, D={first.model.initial_positions.shape[-1]}, "
          f"dt {first.model.dt:g} s; {count} designs uniform in the design bounds, seed "
          f"{args.seed}; compiled (numba {fast.numba.__version__}, up to {fast.max_threads()} "
          f"threads); fastest of {args.rounds} rounds; length: "
          f"{'every candidate ' + format(args.horizon, 'g') + ' s' if fixed else 'the paper'}")
    for name, scenario in scenarios.items():           # warm up: imports, compilation
        start = time.perf_counter()
        run_batches(scenario, first.design.initial[None], 1)
        print(f"  {name}: first run (compile or cache load) {time.perf_counter() - start:.1f} s")
    rows = measure(scenarios, designs, args.batches, args.rounds)
    print(table(rows, COLUMNS))
    reference = args.dynamics[0]
    for row in rows:
        if row["dynamics"] != reference:
            print(f"{row['dynamics']} / {reference}, batch {row['batch']}: "
                  f"{row['ratio']:.2f}x per agent-step")
    return 0


if __name__ == "__main__":
    sys.exit(main())
