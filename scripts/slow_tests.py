"""Mark the slow tests: read pytest's ``--durations=0`` report and update tests/slow_tests.txt.

``pytest -m "not slow"`` is the contributors' fast subset (README, "Contributing"); the
full suite is what CI runs. A test is slow when its setup plus call took at least
``--threshold`` seconds in the measured run (a session fixture's first user pays for its
setup, often a numba compile). Measure the full suite, then the fast subset (a fixture
whose first user was marked moves to the next one), and merge:

    pytest --durations=0 -p no:cacheprovider > durations.log
    python scripts/slow_tests.py durations.log
    pytest -m "not slow" --durations=0 > fast.log && python scripts/slow_tests.py fast.log

Timings move with the machine and its load; the list only grows unless ``--replace``.
"""

from __future__ import annotations

import argparse
import re
from collections import defaultdict
from pathlib import Path

LIST = Path(__file__).resolve().parent.parent / "tests" / "slow_tests.txt"
LINE = re.compile(r"^\s*([0-9.]+)s\s+(setup|call|teardown)\s+(\S+)")


def durations(report: str) -> dict[str, float]:
    """``{node id: setup + call + teardown seconds}`` of a ``--durations=0`` report."""
    total: dict[str, float] = defaultdict(float)
    for line in report.splitlines():
        match = LINE.match(line)
        if match:
            total[match.group(3)] += float(match.group(1))
    return dict(total)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("reports", nargs="+", type=Path)
    parser.add_argument("--threshold", type=float, default=1.0, help="seconds (default 1.0)")
    parser.add_argument("--replace", action="store_true", help="drop the current list first")
    args = parser.parse_args()
    slow = set() if args.replace or not LIST.exists() else {
        line.strip() for line in LIST.read_text().splitlines() if line.strip() and not line.startswith("#")}
    measured = {}
    for report in args.reports:
        measured.update(durations(report.read_text(encoding="utf-8", errors="replace")))
    if not measured:
        raise SystemExit(f"{', '.join(map(str, args.reports))}: no --durations=0 lines found")
    added = {node for node, seconds in measured.items() if seconds >= args.threshold} - slow
    slow |= added
    LIST.write_text("# tests marked slow (scripts/slow_tests.py; setup + call >= threshold)\n"
                    + "".join(f"{node}\n" for node in sorted(slow)))
    print(f"{len(measured)} tests measured, {len(added)} added, {len(slow)} slow in {LIST}")


if __name__ == "__main__":
    main()
