"""Simulation rate of the batched engine on a scenario (default: the paper's).

Draws random design vectors uniformly within the scenario's design bounds
(seeded) and times the engine (what ``formation.simulate`` runs) on them in batches of each given
size. A batch of B runs ``max(B, --designs)`` designs (rounded up to a whole
number of batches), so the batch-1 figure averages over several designs
instead of timing one; every batch size starts from the same designs.

Usage::

    python benchmarks/sim_rate.py [--batches 1,256] [--seed 0] [--repeat N]
                                  [--designs 8] [--scenario paper]
                                  [--engines numpy,fast]

Each backend (``formation.engine.backends.choose(model, name)``: ``numpy``, the
batched numpy loop; ``fast``, the compiled path of ``formation.engine.fast``;
``auto``, what ``formation.simulate`` picks) is timed on the same designs.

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
from formation.engine.backends import NAMES as ENGINES, choose


def parse_batches(text: str) -> list[int]:
    try:
        sizes = [int(part) for part in text.split(",") if part.strip()]
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected sizes like 1,256, got {text!r}") from None
    if not sizes or any(b < 1 for b in sizes):
        raise argparse.ArgumentTypeError(f"expected positive sizes like 1,256, got {text!r}")
    return sizes


def simulate(scenario, designs: np.ndarray, engine: str):
    """What :func:`formation.simulate` does, with the engine chosen (no result packaging)."""
    params = scenario.candidate_params(scenario.design.as_batch(designs))
    return choose(scenario.model, engine).run(scenario.model, params)


def measure(scenario, designs: np.ndarray, batch: int, repeat: int, engine: str) -> dict:
    """Time runs over ``designs`` in chunks of ``batch``; the fastest of ``repeat``."""
    best = math.inf
    for _ in range(repeat):
        results = []
        start = time.perf_counter()
        for i in range(0, len(designs), batch):
            results.append(simulate(scenario, designs[i:i + batch], engine))
        best = min(best, time.perf_counter() - start)
    steps = int(sum(int(r.steps.sum()) for r in results))
    return {
        "engine": engine,
        "batch": batch,
        "sims": len(designs),
        "calls": len(results),
        "time": best,
        "sims_per_s": len(designs) / best,
        "steps": steps,
        "steps_per_sim": steps / len(designs),
        "us_per_step": best / steps * 1e6,
        "feasible": int(sum(sum(f is None for f in r.failure) for r in results)),
        "settled": int(sum(int(r.settled.sum()) for r in results)),
    }


COLUMNS = [
    ("engine", "engine", "{}"),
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


def table(rows: list[dict], columns=COLUMNS) -> str:
    """``rows`` right-aligned under ``columns`` ``(key, heading, format)``, a rule under the head."""
    cells = [[head for _, head, _ in columns]]
    cells += [[fmt.format(row[key]) for key, _, fmt in columns] for row in rows]
    widths = [max(len(r[i]) for r in cells) for i in range(len(columns))]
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
    parser.add_argument("--engines", default="numpy,compiled",
                        help=f"comma-separated engines among {', '.join(ENGINES)} (default: numpy,compiled)")
    args = parser.parse_args(argv)
    if args.repeat < 1 or args.designs < 1:
        parser.error("--repeat and --designs must be at least 1")
    engines = [e.strip() for e in args.engines.split(",") if e.strip()]
    if not engines or any(e not in ENGINES for e in engines):
        parser.error(f"--engines: expected names among {', '.join(ENGINES)}, got {args.engines!r}")

    scenario = formation.load_scenario(args.scenario)
    space = scenario.design
    count = {b: b * math.ceil(max(b, args.designs) / b) for b in args.batches}
    rng = np.random.default_rng(args.seed)
    designs = rng.uniform(space.lower, space.upper, size=(max(count.values()), len(space)))

    print(f"scenario {scenario.source}: {scenario.agents} agents, "
          f"dt {scenario.model.dt:g} s, horizon {scenario.model.steps} steps, order {scenario.model.order}")
    print(f"designs uniform in the design bounds, seed {args.seed}; fastest of {args.repeat}")
    if "compiled" in engines or "auto" in engines:
        try:
            from formation.engine import fast
            print(f"fast path: numba {fast.numba.__version__ if fast.numba else 'missing'}, "
                  f"up to {fast.max_threads()} threads")
        except Exception as exc:  # report and go on: the numpy rows are still wanted
            print(f"fast path unavailable: {type(exc).__name__}: {exc}")
    rows = []
    for engine in engines:
        try:
            simulate(scenario, space.initial[None], engine)  # warm up: imports, compilation
        except ValueError as exc:  # no compiled kernel for a component, or no numba
            print(f"engine {engine}: skipped ({exc})")
            continue
        engine_rows = [measure(scenario, designs[:count[b]], b, args.repeat, engine)
                       for b in args.batches]
        rows.extend(engine_rows)
    if not rows:
        return 1
    print(table(rows))
    for engine in dict.fromkeys(r["engine"] for r in rows):
        mine = [r for r in rows if r["engine"] == engine]
        if len(mine) < 2:
            continue
        first, last = mine[0], mine[-1]
        per_sim = (first["time"] / first["sims"]) / (last["time"] / last["sims"])
        per_step = first["us_per_step"] / last["us_per_step"]
        print(f"{engine}: cost per simulation, batch {first['batch']} / batch {last['batch']}: "
              f"{per_sim:.1f}x (mean steps per simulation {first['steps_per_sim']:.0f} vs "
              f"{last['steps_per_sim']:.0f}); per candidate-step: {per_step:.1f}x")
    return 0


if __name__ == "__main__":
    sys.exit(main())
