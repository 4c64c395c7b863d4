"""How a first compiled result and a warm step grow with the obstacles and the agents.

Usage::

    python benchmarks/compile_growth.py [--obstacles 1 10 50 200] [--agents 4 16 64]
                                        [--unroll-obstacles N] [--unroll-agents N]

Each size runs in a fresh process with its own empty caches (formation's
generated loops, ``FORMATION_CACHE_DIR``, and numba's, ``NUMBA_CACHE_DIR``,
in a temporary directory), on the paper's composition:

* obstacles: the paper's cylinder and ``n - 1`` small cylinders of mixed
  radii far from the path (4 agents);
* agents: ``n`` agents on a ring round the leader (the paper's cylinder).

Printed per size: the first result (``formation.simulate(s, X, backend="compiled")``
of one design, from the loaded scenario, compile included) in wall time and
in CPU time of the process and its helper (the machine is shared: CPU time
moves less with the load), and the warm cost per candidate-step
(``formation.engine.fast.run`` of 64 designs on one thread, best of three,
divided by the observed steps). The ratio of the largest obstacle count's
first result to one obstacle's closes the table. ``--unroll-*`` override
the thresholds of :mod:`formation.engine.fast.arrange` in the measured
processes (to measure where they should be).
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import tempfile
import time

import numpy as np

DESIGNS = 64
HORIZON = 300.0          # s: the warm batch's horizon (the first result runs the paper's)


def _obstacles_override(n: int, seed: int = 0) -> str:
    """The paper's cylinder and ``n - 1`` cylinders of radii 1-8 m, 400-900 m from the path."""
    rng = np.random.default_rng(seed)
    items = ["{kind: circle, center: [0.0, 0.0], radius: 20.0}"]
    for _ in range(n - 1):
        along, across = rng.uniform(-300.0, 300.0), rng.choice([-1.0, 1.0]) * rng.uniform(400, 900)
        x, y = (along - across) / np.sqrt(2.0), (along + across) / np.sqrt(2.0)
        items.append(f"{{kind: circle, center: [{x:.3f}, {y:.3f}], "
                     f"radius: {rng.uniform(1.0, 8.0):.3f}}}")
    return "obstacles=[" + ", ".join(items) + "]"


def _agents_overrides(n: int) -> list[str]:
    """``n`` agents on a ring 3 m apart (at least the paper's 1.5 m from the leader), with
    seeded velocity noise as the paper's (its scale, ``n * 2`` draws)."""
    radius = max(1.5, 3.0 * n / (2.0 * np.pi))
    angles = 2.0 * np.pi * np.arange(n) / n
    positions = ", ".join(f"[{radius * np.cos(a):.4f}, {radius * np.sin(a):.4f}]" for a in angles)
    noise = ", ".join(f"{v:.6f}" for v in np.random.default_rng(0).standard_normal(2 * n))
    return [f"agents.count={n}", f"agents.initial.positions=[{positions}]",
            f"agents.initial.velocity_noise.values=[{noise}]"]


def _cpu() -> float:
    own = resource.getrusage(resource.RUSAGE_SELF)
    helpers = resource.getrusage(resource.RUSAGE_CHILDREN)
    return own.ru_utime + own.ru_stime + helpers.ru_utime + helpers.ru_stime


def child(kind: str, n: int, unroll_obstacles: int | None, unroll_agents: int | None) -> dict:
    """One size, measured in this (fresh) process."""
    import formation
    from formation.engine import fast
    from formation.engine.fast import arrange

    if unroll_obstacles is not None:
        arrange.UNROLL_OBSTACLES = unroll_obstacles
    if unroll_agents is not None:
        arrange.UNROLL_AGENTS = unroll_agents
    overrides = [_obstacles_override(n)] if kind == "obstacles" else _agents_overrides(n)
    scenario = formation.load_scenario("paper", overrides=overrides)
    design = scenario.design.initial[None, :]
    wall, cpu = time.perf_counter(), _cpu()
    formation.simulate(scenario, design, backend="compiled")
    first_wall, first_cpu = time.perf_counter() - wall, _cpu() - cpu
    short = formation.load_scenario("paper", overrides=overrides + [f"time.horizon={HORIZON}"])
    rng = np.random.default_rng(0)
    lower, upper = short.design.lower, short.design.upper
    params = short.candidate_params(lower + (upper - lower) * rng.random((DESIGNS, len(lower))))
    best = np.inf
    for _ in range(3):
        start = time.perf_counter()
        outcome = fast.run(short.model, params, threads=1)
        best = min(best, time.perf_counter() - start)
    steps = int(outcome.steps.sum())
    return {"kind": kind, "n": n, "first_wall": first_wall, "first_cpu": first_cpu,
            "step_ns": 1e9 * best / steps, "steps": steps}


def measure(kind: str, n: int, args) -> dict:
    """:func:`child` in a fresh process with empty caches."""
    with tempfile.TemporaryDirectory(prefix="compile-growth-") as cache:
        env = {**os.environ, "FORMATION_CACHE_DIR": os.path.join(cache, "formation"),
               "NUMBA_CACHE_DIR": os.path.join(cache, "numba")}
        command = [sys.executable, __file__, "--child", kind, str(n)]
        for flag in ("unroll_obstacles", "unroll_agents"):
            if getattr(args, flag) is not None:
                command += [f"--{flag.replace('_', '-')}", str(getattr(args, flag))]
        done = subprocess.run(command, env=env, capture_output=True, text=True, check=False)
    if done.returncode != 0:
        raise RuntimeError(f"{kind} {n} failed:\n{done.stderr[-3000:]}")
    return json.loads(done.stdout.strip().splitlines()[-1])


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--obstacles", type=int, nargs="*", default=[1, 10, 50, 200])
    parser.add_argument("--agents", type=int, nargs="*", default=[4, 16, 64])
    parser.add_argument("--unroll-obstacles", type=int, default=None)
    parser.add_argument("--unroll-agents", type=int, default=None)
    parser.add_argument("--child", nargs=2, metavar=("KIND", "N"), help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.child:
        print(json.dumps(child(args.child[0], int(args.child[1]), args.unroll_obstacles,
                               args.unroll_agents)))
        return 0
    from formation.engine.fast import arrange

    obstacles = arrange.UNROLL_OBSTACLES if args.unroll_obstacles is None else args.unroll_obstacles
    agents = arrange.UNROLL_AGENTS if args.unroll_agents is None else args.unroll_agents
    print(f"paper composition, empty caches per size; thresholds: unroll up to {obstacles} "
          f"obstacles, {agents} agents; "
          f"load average {os.getloadavg()[0]:.2f}")
    print(f"{'what':>10} {'n':>6} {'first result [s]':>17} {'first CPU [s]':>14} "
          f"{'warm [ns/cand-step]':>20}")
    rows = []
    for kind, sizes in (("obstacles", args.obstacles), ("agents", args.agents)):
        for n in sizes:
            row = measure(kind, n, args)
            rows.append(row)
            print(f"{kind:>10} {n:>6} {row['first_wall']:>17.1f} {row['first_cpu']:>14.1f} "
                  f"{row['step_ns']:>20.0f}", flush=True)
    obstacles = [r for r in rows if r["kind"] == "obstacles"]
    if len(obstacles) > 1:
        low, high = obstacles[0], obstacles[-1]
        print(f"first result, {high['n']} obstacles / {low['n']}: "
              f"{high['first_wall'] / low['first_wall']:.2f}x wall, "
              f"{high['first_cpu'] / low['first_cpu']:.2f}x CPU")
    print(f"load average after: {os.getloadavg()[0]:.2f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
