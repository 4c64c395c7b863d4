"""What the safety filter costs per simulation step, on the compiled backend.

Runs the same designs (the paper's three, README's DE and CMA-ES records and
``--designs`` random ones within the bounds, seeded) on ``paper`` (no
filter) and on ``paper-safe`` (``paper`` with the ``cbf`` filter and its six
metrics), and on ``paper-safe`` without the filter metrics (what the filter
alone costs), each on the compiled backend with one thread, caches warm
(every variant is run once before timing; the fastest of ``--repeat`` runs
counts, the variants timed in turn). The designs settle at different times with and without the
filter, so the cost is compared per candidate-step: the wall time over the
observed steps simulated (one candidate advanced by one step).

Usage::

    python benchmarks/filter_cost.py [--designs 16] [--seed 0] [--repeat 5] [--threads 1]

Acceptance (issue 14): with the filter at most 1.5 x the cost without.
"""

from __future__ import annotations

import argparse
import math
import time

import numpy as np

import formation
from formation.engine.backends import CompiledBackend

REFERENCES = [
    [20, 30, 50, 20, 30, 50],
    [24.0777, 0.0021, 66.2946, 16.8299, 22.0434, 50.8013],
    [91.9202, 1.5019, 82.4238, 14.4036, 34.2422, 409.6430],
    [98.01440447875092, 1.6135630772798841, 97.93946217133877, 13.938112087325583,
     8.362262266475849, 66.80458830698645],
    [99.9750239772025, 1.03705916441212, 95.7199870313985, 15.42469181579336,
     7.7181017835304715, 426.96649560932354],
]
FILTER_METRICS = ("min_barrier", "filter_")


def variants():
    """(label, scenario) of the three variants."""
    paper = formation.load_scenario("paper")
    safe = formation.load_scenario("paper-safe")
    bare = formation.load_scenario("paper-safe")
    bare.model.metrics = [m for m in bare.model.metrics
                          if not m.result_name.startswith(FILTER_METRICS)]
    return [("paper (no filter)", paper), ("paper-safe (cbf + its 6 metrics)", safe),
            ("paper-safe, cbf without its metrics", bare)]


def measure(scenarios, designs, repeat, threads):
    """The fastest of ``repeat`` runs of each scenario, the variants interleaved (round robin, so
    that a slow spell of a shared machine does not fall on one variant only)."""
    backend = CompiledBackend(threads=threads)
    jobs = []
    for scenario in scenarios:
        if backend.unsupported(scenario.model):
            raise SystemExit(f"not compiled: {backend.unsupported(scenario.model)}")
        params = scenario.candidate_params(scenario.design.as_batch(designs))
        result = backend.run(scenario.model, params)          # warm: compile or load the loop
        jobs.append((scenario, params, result))
    best = [math.inf] * len(jobs)
    for _ in range(repeat):
        for k, (scenario, params, _) in enumerate(jobs):
            start = time.perf_counter()
            backend.run(scenario.model, params)
            best[k] = min(best[k], time.perf_counter() - start)
    rows = []
    for (_, _, result), seconds in zip(jobs, best):
        steps = int(result.steps.sum())
        rows.append({"time": seconds, "steps": steps, "ns": seconds / steps * 1e9,
                     "failed": sum(f is not None for f in result.failure)})
    return rows


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--designs", type=int, default=16, help="random designs besides the "
                        "five references (default: 16)")
    parser.add_argument("--seed", type=int, default=0, help="seed of the random designs")
    parser.add_argument("--repeat", type=int, default=5, help="timed runs; the fastest counts")
    parser.add_argument("--threads", type=int, default=1, help="compiled threads (default: 1)")
    args = parser.parse_args(argv)
    runs = variants()
    design = runs[0][1].design
    rng = np.random.default_rng(args.seed)
    randoms = design.lower + rng.uniform(size=(args.designs, len(design.lower))) * (
        design.upper - design.lower)
    designs = np.vstack([REFERENCES, randoms]) if args.designs else np.array(REFERENCES, float)
    rows = list(zip([label for label, _ in runs],
                    measure([scenario for _, scenario in runs], designs, args.repeat,
                            args.threads)))
    base = rows[0][1]["ns"]
    print(f"{len(designs)} designs (5 references + {args.designs} random, seed {args.seed}), "
          f"compiled backend, {args.threads} thread(s), fastest of {args.repeat}, caches warm")
    head = ("variant", "time [s]", "steps", "ns/cand-step", "ratio", "failed")
    cells = [head] + [(label, f"{r['time']:.3f}", f"{r['steps']:d}", f"{r['ns']:.0f}",
                       f"{r['ns'] / base:.2f}x", f"{r['failed']:d}") for label, r in rows]
    widths = [max(len(c[i]) for c in cells) for i in range(len(head))]
    for n, cell in enumerate(cells):
        print("  ".join(c.ljust(w) if i == 0 else c.rjust(w)
                        for i, (c, w) in enumerate(zip(cell, widths))))
        if n == 0:
            print("  ".join("-" * w for w in widths))
    ratio = rows[1][1]["ns"] / base
    print(f"filter cost: {ratio:.2f}x per candidate-step with its metrics "
          f"(acceptance <= 1.5x: {'met' if ratio <= 1.5 else 'NOT met'})")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
