"""Run directories: one command's records, its identity and a lock against a second writer.

A run directory belongs to one *kind* of command (``optimize``, ``compare``,
``pareto``) and to one run of it. ``run.json`` holds the run's identity: the
command kind, the package version, a digest of the resolved scenario (every
``--set`` applied, as canonical data) and the command's options. A command
that finds another identity there refuses to touch the directory and says
what differs, so a resume never mixes the records of two runs.

While a command writes, the directory holds ``.lock`` with the writer's pid
and host; a second process is refused. A lock whose process no longer runs
on this host (a ``kill -9``, a power cut) is stale: it is removed, with a
note.
"""

from __future__ import annotations

import hashlib
import json
import os
import socket
import sys
import time
from contextlib import contextmanager
from pathlib import Path
from typing import Iterator

from formation.errors import StudyError

KINDS = ("optimize", "compare", "pareto")
"""The commands that own run directories; each writes into a directory of its own kind only."""

LOCK_NAME = ".lock"
IDENTITY_NAME = "run.json"
SCENARIO_NAME = "scenario.yaml"


INPUT_FILES = "input_files"
"""Identity key: ``{path: SHA-256}`` of the files a scenario read (see :func:`with_inputs`)."""


def with_inputs(identity: dict, scenario) -> dict:
    """``identity`` with the digests of the files ``scenario`` read, if it read any (a run whose
    scenario reads none keeps the identity it always had, so its resume is unchanged)."""
    files = scenario.input_files
    return {**identity, INPUT_FILES: files} if files else identity


def note(message: str) -> None:
    """Tell the user about a repair the toolkit made (one line on stderr)."""
    print(f"formation: note: {message}", file=sys.stderr, flush=True)


def scenario_digest(tree) -> str:
    """SHA-256 of the resolved scenario tree as canonical JSON (keys sorted, floats by repr)."""
    text = json.dumps(tree, sort_keys=True, separators=(",", ":"), allow_nan=True, default=repr)
    return hashlib.sha256(text.encode("utf-8")).hexdigest()


def package_version() -> str:
    from formation import __version__

    return __version__


def tree_differences(old, new, path: str = "", limit: int = 3) -> list[str]:
    """Dotted paths where two plain scenario trees differ, with both values (at most ``limit``)."""
    found: list[str] = []

    def walk(a, b, where):
        if len(found) >= limit:
            return
        if isinstance(a, dict) and isinstance(b, dict):
            for key in list(a) + [k for k in b if k not in a]:
                walk(a.get(key, "<absent>"), b.get(key, "<absent>"), f"{where}.{key}" if where else str(key))
        elif isinstance(a, list) and isinstance(b, list) and len(a) == len(b):
            for i, (x, y) in enumerate(zip(a, b)):
                walk(x, y, f"{where}[{i}]")
        elif a != b and not (a != a and b != b):  # nan equals nan here
            found.append(f"{where or '<root>'} was {_short(a)}, now {_short(b)}")

    walk(old, new, path)
    return found


def _short(value) -> str:
    text = json.dumps(value, default=repr)
    return text if len(text) <= 40 else text[:37] + "..."


class RunDirectory:
    """A run directory opened by one command: identity checked, lock held.

    Use as a context manager::

        with RunDirectory(out).open("optimize", identity, tree) as run:
            cache = load_cache(run.records, problem)
            ...

    Parameters
    ----------
    path : Path
    """

    def __init__(self, path: Path):
        self.path = Path(path)
        self.locked = False

    @property
    def records(self) -> Path:
        """``evaluations.csv``: one row per evaluation."""
        return self.path / "evaluations.csv"

    def open(self, kind: str, identity: dict, tree=None) -> "RunDirectory":
        """Create or reopen the directory for ``kind`` with ``identity``; lock it.

        Parameters
        ----------
        kind : {"optimize", "compare", "pareto"}
        identity : dict
            Plain data that must equal the recorded identity to resume
            (the scenario digest is added from ``tree``).
        tree : dict, optional
            The resolved scenario; written to ``scenario.yaml`` and digested.

        Raises
        ------
        StudyError
            The path is not a directory, the directory is in use, or it holds
            another kind of run or another run.
        """
        if kind not in KINDS:
            raise ValueError(f"kind: expected one of {', '.join(KINDS)}, got {kind!r}")
        self._make()
        self.lock()
        try:
            full = {"kind": kind, "version": package_version(), **identity}
            if tree is not None:
                full["scenario_digest"] = scenario_digest(tree)
            self._check_identity(full, tree)
            from formation.output import write_json, write_text

            write_json(self.path / IDENTITY_NAME, full)
            if tree is not None:
                import yaml

                write_text(self.path / SCENARIO_NAME, yaml.safe_dump(tree, sort_keys=False))
        except BaseException:
            self.unlock()
            raise
        return self

    def __enter__(self) -> "RunDirectory":
        return self

    def __exit__(self, *exc) -> None:
        self.unlock()

    def _make(self) -> None:
        if self.path.exists() and not self.path.is_dir():
            raise StudyError(f"{self.path}: --out must be a directory; this is a file or a device")
        try:
            self.path.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise StudyError(f"{self.path}: cannot create the run directory ({exc.strerror or exc})") from None

    # -- identity ---------------------------------------------------------------
    def _check_identity(self, identity: dict, tree) -> None:
        path = self.path / IDENTITY_NAME
        if not path.exists():
            if self.records.exists():
                raise StudyError(f"{self.path}: holds evaluations.csv but no run.json, so its run is "
                                 f"unknown; use another --out")
            return
        try:
            previous = json.loads(_read_small(path))
        except (OSError, ValueError) as exc:
            raise StudyError(f"{path}: unreadable ({exc}); delete the directory or use another --out") from None
        if not isinstance(previous, dict):
            raise StudyError(f"{path}: not a run description; delete the directory or use another --out")
        identity = json.loads(json.dumps(identity))
        if previous == identity:
            return
        if previous.get("kind", "optimize") != identity["kind"]:
            raise StudyError(f"{self.path}: holds a run of 'formation {previous.get('kind', 'optimize')}', "
                             f"not of 'formation {identity['kind']}'; use another --out")
        raise StudyError(f"{self.path}: holds a different run ({self._what_differs(previous, identity, tree)}); "
                         f"use another --out")

    def _what_differs(self, previous: dict, identity: dict, tree) -> str:
        keys = [k for k in identity if previous.get(k) != identity[k]]
        keys += [k for k in previous if k not in identity]
        parts = []
        for key in keys:
            if key == "scenario_digest":
                parts.append("the resolved scenario differs" + self._scenario_detail(tree))
            elif key == INPUT_FILES:
                before, now = previous.get(key) or {}, identity.get(key) or {}
                changed = sorted(p for p in set(before) | set(now) if before.get(p) != now.get(p))
                parts.append("the contents of " + ", ".join(changed) + " changed since the run "
                             "started")
            else:
                parts.append(f"{key} was {_short(previous.get(key))}, now {_short(identity.get(key))}")
        return "; ".join(parts)

    def _scenario_detail(self, tree) -> str:
        import yaml

        try:
            old = yaml.safe_load(_read_small(self.path / SCENARIO_NAME))
        except (OSError, ValueError, yaml.YAMLError):
            return ""
        found = tree_differences(old, tree) if tree is not None else []
        return f": {', '.join(found)}" if found else ""

    # -- the lock ---------------------------------------------------------------
    def lock(self) -> None:
        """Take ``.lock`` (pid and host); refuse when a live process holds it, clear a stale one."""
        lock = self.path / LOCK_NAME
        mine = {"pid": os.getpid(), "host": socket.gethostname(), "since": time.time()}
        for _ in range(3):
            if _create_exclusive(lock, json.dumps(mine)):
                self.locked = True
                return
            holder = _read_lock(lock)
            if holder is None:  # vanished between our two looks: try again
                continue
            if _alive(holder):
                raise StudyError(f"{self.path}: in use by process {holder.get('pid')} on "
                                 f"{holder.get('host')}; wait for it, or delete {lock} if no such "
                                 f"process runs")
            note(f"{self.path}: removed a stale lock of process {holder.get('pid')} on {holder.get('host')}")
            lock.unlink(missing_ok=True)
        raise StudyError(f"{self.path}: cannot take {lock}; delete it if no formation command runs there")

    def unlock(self) -> None:
        if self.locked:
            (self.path / LOCK_NAME).unlink(missing_ok=True)
            self.locked = False


def _create_exclusive(path: Path, text: str) -> bool:
    """Write ``text`` to ``path`` only if it does not exist; the file appears complete or not at all."""
    temporary = path.with_name(f"{path.name}.{os.getpid()}.tmp")
    temporary.write_text(text, encoding="utf-8")
    try:
        os.link(temporary, path)
        return True
    except FileExistsError:
        return False
    finally:
        temporary.unlink(missing_ok=True)


def _read_lock(path: Path) -> dict | None:
    try:
        holder = json.loads(_read_small(path))
    except FileNotFoundError:
        return None
    except (OSError, ValueError):
        return {"pid": None, "host": None}
    return holder if isinstance(holder, dict) else {"pid": None, "host": None}


def _alive(holder: dict) -> bool:
    """Whether the lock's holder may still run (a lock from another host counts as alive)."""
    pid, host = holder.get("pid"), holder.get("host")
    if host != socket.gethostname():
        return host is not None
    if not isinstance(pid, int) or pid <= 0:
        return False
    if pid == os.getpid():
        return True
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def _read_small(path: Path, limit: int = 1 << 20) -> str:
    """A small regular file's text (refuses devices and anything over ``limit`` bytes)."""
    if not os.path.isfile(path):  # checked before opening: a FIFO would block the open
        if not os.path.exists(path):
            raise FileNotFoundError(path)
        raise ValueError("not a regular file")
    with open(path, "rb") as stream:
        if os.fstat(stream.fileno()).st_size > limit:
            raise ValueError(f"larger than {limit} bytes")
        return stream.read(limit + 1).decode("utf-8")


@contextmanager
def claim(out: Path | None, kind: str, identity: dict, tree=None) -> Iterator[RunDirectory | None]:
    """Open ``out`` as a run directory of ``kind`` for the block (nothing when ``out`` is None).

    For commands that write a directory without resuming from it (``pareto``,
    the top of ``compare``): the directory is locked while the block runs and
    refused if it holds another kind of run or another run.
    """
    if out is None:
        yield None
        return
    run = RunDirectory(out).open(kind, identity, tree)
    try:
        yield run
    finally:
        run.unlock()
