"""Simulation rate of the batched engine on a scenario (default: the paper's).

Draws random design vectors uniformly within the scenario's design bounds
(seeded) and times ``formation.simulate`` on them in batches of each given
size. A batch of B runs ``max(B, --designs)`` designs (rounded up to a whole
number of batches), so the batch-1 figure averages over several designs
instead of timing one; every batch size starts from the same designs.

Usage::

    python benchmarks/sim_rate.py [--batches 1,256] [--seed 0] [--repeat N]
                                  [--designs 8] [--scenario paper]

Columns: simulations per second; observed steps simulated in all and per
simulation; wall time per candidate-step (one candidate advanced by one
step); feasible and settled counts. Random designs differ widely in length
(a run that never settles goes to the horizon), so compare batch sizes by
the cost per candidate-step first; the cost per simulation is also given.
"""

from __future__ import annotations

import argparse
import math
import sys
import time

import numpy as np

import formation


def parse_batches(text: str) -> list[int]:
    try:
        sizes = [int(part) for part in text.split(",") if part.strip()]
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected sizes like 1,256, got {text!r}") from None
    if not sizes or any(b < 1 for b in sizes):
        raise argparse.ArgumentTypeError(f"expected positive sizes like 1,256, got {text!r}")
    return sizes


def measure(scenario, designs: np.ndarray, batch: int, repeat: int) -> dict:
    """Time ``simulate`` over ``designs`` in chunks of ``batch``; the fastest of ``repeat``."""
    best = math.inf
    for _ in range(repeat):
        results = []
        start = time.perf_counter()
        for i in range(0, len(designs), batch):
            results.append(formation.simulate(scenario, designs[i:i + batch]))
        best = min(best, time.perf_counter() - start)
    steps = int(sum(int(r.steps.sum()) for r in results))
    return {
        "batch": batch,
        "sims": len(designs),
        "calls": len(results),
        "time": best,
        "sims_per_s": len(designs) / best,
        "steps": steps,
        "steps_per_sim": steps / len(designs),
        "us_per_step": best / steps * 1e6,
        "feasible": int(sum(int(r.feasible.sum()) for r in results)),
        "settled": int(sum(int(r.settled.sum()) for r in results)),
    }


COLUMNS = [
    ("batch", "batch", "{:d}"),
    ("sims", "sims", "{:d}"),
    ("calls", "calls", "{:d}"),
    ("time", "time [s]", "{:.3f}"),
    ("sims_per_s", "sims/s", "{:.2f}"),
    ("steps", "steps", "{:d}"),
    ("steps_per_sim", "steps/sim", "{:.1f}"),
    ("us_per_step", "us/cand-step", "{:.2f}"),
    ("feasible", "feasible", "{:d}"),
    ("settled", "settled", "{:d}"),
]


def table(rows: list[dict]) -> str:
    cells = [[head for _, head, _ in COLUMNS]]
    cells += [[fmt.format(row[key]) for key, _, fmt in COLUMNS] for row in rows]
    widths = [max(len(r[i]) for r in cells) for i in range(len(COLUMNS))]
    lines = ["  ".join(c.rjust(w) for c, w in zip(r, widths)) for r in cells]
    lines.insert(1, "  ".join("-" * w for w in widths))
    return "\n".join(lines)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--batches", type=parse_batches, default=[1, 256],
                        help="comma-separated batch sizes (default: 1,256)")
    parser.add_argument("--seed", type=int, default=0, help="seed of the random designs (default: 0)")
    parser.add_argument("--repeat", type=int, default=1,
                        help="time each batch size N times and keep the fastest (default: 1)")
    parser.add_argument("--designs", type=int, default=8,
                        help="at least this many designs per batch size (default: 8)")
    parser.add_argument("--scenario", default="paper", help="scenario file or bundled name (default: paper)")
    args = parser.parse_args(argv)
    if args.repeat < 1 or args.designs < 1:
        parser.error("--repeat and --designs must be at least 1")

    scenario = formation.load_scenario(args.scenario)
    space = scenario.design
    count = {b: b * math.ceil(max(b, args.designs) / b) for b in args.batches}
    rng = np.random.default_rng(args.seed)
    designs = rng.uniform(space.lower, space.upper, size=(max(count.values()), len(space)))
    formation.simulate(scenario, None)  # warm up: imports, plug-in loading, caches

    print(f"scenario {scenario.source}: {scenario.agents} agents, "
          f"dt {scenario.model.dt:g} s, horizon {scenario.model.steps} steps, order {scenario.model.order}")
    print(f"designs uniform in the design bounds, seed {args.seed}; fastest of {args.repeat}")
    rows = []
    for b in args.batches:
        rows.append(measure(scenario, designs[:count[b]], b, args.repeat))
    print(table(rows))
    if len(rows) > 1:
        first, last = rows[0], rows[-1]
        per_sim = (first["time"] / first["sims"]) / (last["time"] / last["sims"])
        per_step = first["us_per_step"] / last["us_per_step"]
        print(f"cost per simulation, batch {first['batch']} / batch {last['batch']}: {per_sim:.1f}x "
              f"(mean steps per simulation {first['steps_per_sim']:.0f} vs {last['steps_per_sim']:.0f})")
        print(f"cost per candidate-step, batch {first['batch']} / batch {last['batch']}: {per_step:.1f}x")
    return 0


if __name__ == "__main__":
    sys.exit(main())
