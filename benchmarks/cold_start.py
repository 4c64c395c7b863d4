"""How long a first run takes with every cache empty, and a later run from a filled cache.

Runs, in fresh processes sharing empty caches of their own (the generated
loops' directory ``FORMATION_CACHE_DIR`` and numba's ``NUMBA_CACHE_DIR``),
as a user's first commands after installing:

* ``formation simulate paper``, cold: a batch this small runs on numpy while
  the step loop is not compiled (``backends.SMALL_BATCH``), so it compiles
  nothing;
* ``formation reproduce``, cold: compiles the paper's step loop (one driver);

then both again with the caches reproduce filled (load, no compile), and the
time to load the paper's loop from that cache alone.

    python benchmarks/cold_start.py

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
             "t = time.perf_counter(); fast.warmup(s.model)\n"
             "print(f'{time.perf_counter() - t:.3f}')\n")


def timed(argv: list[str], env: dict) -> float:
    start = time.perf_counter()
    subprocess.run(argv, env=env, check=True, stdout=subprocess.DEVNULL)
    return time.perf_counter() - start


def main() -> None:
    argparse.ArgumentParser(description=__doc__.splitlines()[0]).parse_args()
    exe = shutil.which("formation") or sys.exit("formation is not installed in this environment")
    print(f"python {sys.version.split()[0]}; load average {os.getloadavg()[0]:.2f}; "
          f"{os.cpu_count()} cores")
    with tempfile.TemporaryDirectory() as caches, tempfile.TemporaryDirectory() as out:
        env = {**os.environ, "FORMATION_CACHE_DIR": os.path.join(caches, "formation"),
               "NUMBA_CACHE_DIR": os.path.join(caches, "numba")}
        times = {}
        for state in ("cold", "warm"):
            for name, argv in COMMANDS.items():
                extra = ["--out", os.path.join(out, state)] if name == "reproduce" else []
                times[name, state] = timed([exe, *argv, *extra], env)
        load = subprocess.run([sys.executable, "-c", LOAD_ONLY], env=env, check=True,
                              capture_output=True, text=True).stdout.strip()
    for name, argv in COMMANDS.items():
        print(f"formation {' '.join(argv):<16} cold {times[name, 'cold']:6.1f} s   "
              f"warm {times[name, 'warm']:6.1f} s")
    print(f"the paper's loop loaded from the filled cache in {float(load):.2f} s")


if __name__ == "__main__":
    main()
