"""How long a first run takes with every cache empty, and a later run from a filled cache.

Runs, each in a fresh process with empty caches of its own (the generated
loops' directory ``FORMATION_CACHE_DIR`` and numba's ``NUMBA_CACHE_DIR``),
as a user's first commands after installing:

* ``formation simulate paper`` (one composition compiled, serial driver);
* ``formation reproduce`` (the paper's composition, serial and parallel drivers);

then each again with the caches it filled (load, no compile). Prints the wall
times and the part spent compiling or loading the step loop (from the
``--json``-less run's own clock: the time of a warm-up of the scenario's loop).

    python benchmarks/cold_start.py            # both commands, cold then warm
    python benchmarks/cold_start.py --only simulate

Targets (issue 12): cold ``simulate paper`` <= 10 s, cold ``reproduce`` <= 20 s
on a two-core machine; from a filled cache under 1 s of compile or load.
"""

from __future__ import annotations

import argparse
import os
import shutil
import subprocess
import sys
import tempfile
import time

COMMANDS = {
    "simulate": ["simulate", "paper"],
    "reproduce": ["reproduce"],
}

LOAD_ONLY = ("import time, formation\n"
             "from formation import fast\n"
             "s = formation.load_scenario('paper')\n"
             "t = time.perf_counter(); fast.warmup(s.model, threads=1)\n"
             "print(f'{time.perf_counter() - t:.3f}')\n")


def timed(argv: list[str], env: dict) -> float:
    start = time.perf_counter()
    subprocess.run(argv, env=env, check=True, stdout=subprocess.DEVNULL)
    return time.perf_counter() - start


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--only", choices=sorted(COMMANDS))
    args = parser.parse_args()
    exe = shutil.which("formation") or sys.exit("formation is not installed in this environment")
    print(f"python {sys.version.split()[0]}; load average {os.getloadavg()[0]:.2f}; "
          f"{os.cpu_count()} cores")
    for name, argv in COMMANDS.items():
        if args.only and name != args.only:
            continue
        with tempfile.TemporaryDirectory() as caches, tempfile.TemporaryDirectory() as out:
            env = {**os.environ, "FORMATION_CACHE_DIR": os.path.join(caches, "formation"),
                   "NUMBA_CACHE_DIR": os.path.join(caches, "numba")}
            extra = ["--out", os.path.join(out, "cold")] if name == "reproduce" else []
            cold = timed([exe, *argv, *extra], env)
            extra = ["--out", os.path.join(out, "warm")] if name == "reproduce" else []
            warm = timed([exe, *argv, *extra], env)
            load = subprocess.run([sys.executable, "-c", LOAD_ONLY], env=env, check=True,
                                  capture_output=True, text=True).stdout.strip()
            print(f"formation {' '.join(argv):<16} cold {cold:6.1f} s   warm {warm:6.1f} s   "
                  f"loop load from the filled cache {float(load):.2f} s")


if __name__ == "__main__":
    main()
