"""The compiled fast path against the numpy engine on the paper scenario.

Random design vectors uniform within the design bounds (seeded) are
simulated in batches of 1, 64 and 1024 on both engines through
``formation.engine.run``. The numpy engine is slow at batch 1 (a run that
never settles is 30 000 steps at ~0.2 ms each), so it simulates only the
first ``--numpy-designs`` designs of a set; compare engines by the cost per
candidate-step (one candidate advanced by one step), which does not depend
on how long the chosen designs run. Batch 1024 runs on the fast path only;
the numpy figure beside it is a 64-design subset in one batch.

The cold figures are measured in fresh processes with an empty numba cache
(compilation) and then with that cache filled (a later process's start-up).

Usage::

    python benchmarks/fast_vs_numpy.py [--seed 0] [--numpy-designs 8] [--no-cold]
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time

import numpy as np

import formation
from formation import engine, fast

COLD = ("import time; t = time.perf_counter(); import formation.fast as f; f.warmup(); "
        "import formation; s = formation.load_scenario('paper'); "
        "from formation import engine; "
        "engine.run(s.model, s.candidate_params(s.design.initial[None]), engine='fast'); "
        "print(time.perf_counter() - t)")


def cold_start(cache_dir: str) -> float:
    """Seconds from import to a first fast-path result in a fresh process using ``cache_dir``."""
    env = dict(os.environ, NUMBA_CACHE_DIR=cache_dir)
    out = subprocess.run([sys.executable, "-c", COLD], env=env, capture_output=True, text=True,
                         check=True)
    return float(out.stdout.strip().splitlines()[-1])


def timed(scenario, designs, batch, name, threads=None):
    """Simulate ``designs`` in chunks of ``batch`` on engine ``name``; wall time and steps."""
    start = time.perf_counter()
    steps = 0
    outcomes = []
    for i in range(0, len(designs), batch):
        params = scenario.candidate_params(designs[i:i + batch])
        if name == "fast":
            outcome = fast.run(scenario.model, params, threads=threads)
        else:
            outcome = engine.run(scenario.model, params, engine="numpy")
        steps += int(outcome.steps.sum())
        outcomes.append(outcome)
    return time.perf_counter() - start, steps, outcomes


def row(label, batch, threads, n, seconds, steps):
    per_step = seconds / steps * 1e6
    print(f"{label:6s} {batch:6d} {threads:>7} {n:7d} {n / seconds:10.1f} {per_step:12.4f} "
          f"{steps / n:10.0f} {seconds:9.2f}")
    return per_step


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--numpy-designs", type=int, default=8,
                        help="designs the numpy engine simulates at batch 1 (default 8)")
    parser.add_argument("--no-cold", action="store_true", help="skip the fresh-process timings")
    args = parser.parse_args(argv)

    scenario = formation.load_scenario("paper")
    lower, upper = scenario.design.lower, scenario.design.upper
    rng = np.random.default_rng(args.seed)
    designs = lower + (upper - lower) * rng.random((1024, len(lower)))
    cores = fast.max_threads()
    print(f"paper scenario, {len(designs)} designs uniform in the bounds (seed {args.seed}); "
          f"numba {fast.numba.__version__}, {cores} threads available; "
          f"numpy power loop reused: {bool(fast.power_loop())}")
    print(f"load average before: {os.getloadavg()[0]:.2f} (other processes skew the figures, "
          f"the threaded ones most)")

    if not args.no_cold:
        with tempfile.TemporaryDirectory() as cache:
            compile_s = cold_start(cache)
            cached_s = cold_start(cache)
        print(f"cold start (fresh process to first result): {compile_s:.1f} s compiling into an "
              f"empty numba cache, {cached_s:.2f} s with the cache filled")
    warm = fast.warmup()
    print(f"this process: kernels ready in {warm:.2f} s")

    print(f"\n{'engine':6s} {'batch':>6s} {'threads':>7s} {'designs':>7s} {'sims/s':>10s} "
          f"{'us/cand-step':>12s} {'steps/sim':>10s} {'wall s':>9s}")
    cost = {}
    # batch 1
    seconds, steps, _ = timed(scenario, designs[:args.numpy_designs], 1, "numpy")
    cost["numpy", 1] = row("numpy", 1, 1, args.numpy_designs, seconds, steps)
    seconds, steps, _ = timed(scenario, designs[:64], 1, "fast", threads=1)
    cost["fast", 1] = row("fast", 1, 1, 64, seconds, steps)
    # batch 64: the same 64 designs on both
    seconds, steps, numpy_64 = timed(scenario, designs[:64], 64, "numpy")
    cost["numpy", 64] = row("numpy", 64, 1, 64, seconds, steps)
    for threads in sorted({1, cores}):
        seconds, steps, fast_64 = timed(scenario, designs[:64], 64, "fast", threads=threads)
        cost["fast", 64, threads] = row("fast", 64, threads, 64, seconds, steps)
    # batch 1024: fast only
    for threads in sorted({1, cores}):
        seconds, steps, _ = timed(scenario, designs, 1024, "fast", threads=threads)
        cost["fast", 1024, threads] = row("fast", 1024, threads, 1024, seconds, steps)

    print("\nspeed-up per candidate-step (numpy / fast):")
    print(f"  batch 1:    {cost['numpy', 1] / cost['fast', 1]:8.0f}x   (fast on one thread)")
    for threads in sorted({1, cores}):
        print(f"  batch 64:   {cost['numpy', 64] / cost['fast', 64, threads]:8.0f}x   "
              f"(fast on {threads} thread{'s' if threads > 1 else ''}; same designs)")
    for threads in sorted({1, cores}):
        print(f"  batch 1024: {cost['numpy', 64] / cost['fast', 1024, threads]:8.0f}x   "
              f"(fast on {threads} thread{'s' if threads > 1 else ''}, against numpy's batch 64)")

    a, b = numpy_64[0], fast_64[0]
    same = (np.array_equal(a.steps, b.steps) and a.failure == b.failure
            and all(np.array_equal(a.metrics[k], b.metrics[k], equal_nan=True) for k in a.metrics))
    worst = max(float(np.nanmax(np.abs(a.metrics[k] - b.metrics[k]), initial=0.0))
                for k in a.metrics)
    print(f"\nbatch-64 outcomes, numpy vs fast: bit-identical {same}, largest metric difference "
          f"{worst:.3g}")
    print(f"load average after: {os.getloadavg()[0]:.2f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
