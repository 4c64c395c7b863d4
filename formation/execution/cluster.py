"""Joining a Dask cluster politely: the address checked, a bounded connect, workers awaited.

Everything here fails with one line that names the option at fault, before a
``distributed.Client`` can hang or print a traceback:

- :func:`parse_scheduler` checks ``--scheduler`` before anything connects:
  ``local:N`` or ``tcp://HOST:PORT``, nothing else (``tls://`` needs
  certificates the option cannot give);
- :func:`probe` opens a plain socket to ``HOST:PORT`` within ``--connect-timeout``
  and reads the first bytes of the handshake a Dask scheduler sends on accept:
  a closed port is refused at once, a server that is not Dask (an HTTP server
  waits for a request) answers nothing, or nonsense;
- :func:`await_workers` waits up to ``--wait-workers`` seconds for a worker,
  saying so, in a loop that Ctrl-C stops;
- :func:`check_workers` asks every worker for the toolkit's version (a
  builtin ``eval``, which any Python can unpickle) and names a worker that
  cannot import it, and the module it misses.

Dask is imported inside the functions (``pip install "formation-toolkit[dask]"``).
"""

from __future__ import annotations

import socket
import struct
import time
from dataclasses import dataclass
from typing import Callable

from formation.errors import ClusterFailure, ExecutorError

EXPECTED = "expected local:N or tcp://HOST:PORT (PORT 1-65535)"
"""What ``--scheduler`` accepts, as every refusal says."""

HANDSHAKE_LIMIT = 1 << 20
"""The largest first frame a Dask scheduler's handshake may announce (bytes); a few dozen is usual."""

POLL = 0.25
"""Seconds between two looks at the cluster while waiting."""


@dataclass(frozen=True)
class SchedulerAddress:
    """A parsed ``--scheduler``: ``local`` with ``count`` workers, or ``tcp`` with host and port."""

    kind: str
    text: str
    count: int = 0
    host: str = ""
    port: int = 0


def parse_scheduler(text: str) -> SchedulerAddress:
    """Check ``--scheduler`` without connecting anywhere.

    Parameters
    ----------
    text : str
        ``local:N`` or ``tcp://HOST:PORT`` (``HOST`` a name, an IPv4 address or ``[IPv6]``).

    Returns
    -------
    SchedulerAddress

    Raises
    ------
    ExecutorError
        Anything else, naming ``--scheduler`` and what it expects.
    """
    text = str(text).strip()
    if text.startswith("local:"):
        count = text[len("local:"):]
        if not count.isdigit() or int(count) < 1:
            raise ExecutorError(f"--scheduler local:N: expected an integer >= 1, got {count!r}")
        return SchedulerAddress("local", text, count=int(count))
    scheme, sep, rest = text.partition("://")
    if not sep:
        raise ExecutorError(f"--scheduler: {EXPECTED}, got {text!r}")
    if scheme != "tcp":
        why = (" (tls:// needs certificates, which --scheduler cannot give)"
               if scheme == "tls" else f" (the {scheme}:// protocol is not supported)")
        raise ExecutorError(f"--scheduler: {EXPECTED}, got {text!r}{why}")
    host, port = _host_port(rest, text)
    return SchedulerAddress("tcp", f"tcp://{rest}", host=host, port=port)


def _host_port(rest: str, text: str) -> tuple[str, int]:
    if rest.startswith("["):
        host, bracket, tail = rest[1:].partition("]")
        colon, port = tail[:1], tail[1:]
        ok = bracket and colon == ":"
    else:
        host, colon, port = rest.rpartition(":")
        ok = bool(colon) and ":" not in host
    if not ok or not host or any(c in host for c in "/?#@ "):
        raise ExecutorError(f"--scheduler: {EXPECTED}, got {text!r} (no HOST:PORT)")
    if not (port.isascii() and port.isdigit()) or not 1 <= int(port) <= 65535:
        raise ExecutorError(f"--scheduler: {EXPECTED}, got {text!r} (port {port!r})")
    return host, int(port)


def probe(address: SchedulerAddress, timeout: float) -> None:
    """Check that a Dask scheduler listens at ``address`` (a plain socket, at most ``timeout`` s).

    Raises
    ------
    ExecutorError
        Nothing listens, the host is unknown, or what answers is not a Dask scheduler.
    """
    where = f"--scheduler {address.text}"
    try:
        with socket.create_connection((address.host, address.port), timeout=timeout) as conn:
            conn.settimeout(timeout)
            header = _read(conn, 8)
    except socket.timeout:
        raise ExecutorError(f"{where}: nothing answered within {timeout:g} s (--connect-timeout); "
                            f"is a Dask scheduler listening there?") from None
    except OSError as exc:
        raise ExecutorError(f"{where}: cannot reach it ({exc.strerror or exc}); "
                            f"is a Dask scheduler listening there?") from None
    size = struct.unpack("<Q", header)[0] if len(header) == 8 else 0
    if not 0 < size <= HANDSHAKE_LIMIT:
        said = header.decode("ascii", "replace").strip() or "nothing"
        raise ExecutorError(f"{where}: not a Dask scheduler (it answered {said[:20]!r})")


def _read(conn: socket.socket, count: int) -> bytes:
    data = b""
    while len(data) < count:
        chunk = conn.recv(count - len(data))
        if not chunk:
            break
        data += chunk
    return data


def connect(address: SchedulerAddress, timeout: float):
    """A ``distributed.Client`` of the scheduler at ``address`` (probed first).

    Raises
    ------
    ExecutorError
    """
    from distributed import Client

    probe(address, timeout)
    try:
        return Client(address.text, timeout=timeout)
    except (OSError, TimeoutError) as exc:
        raise ExecutorError(f"--scheduler {address.text}: cannot join ({type(exc).__name__}: "
                            f"{_first_line(exc)}; --connect-timeout {timeout:g} s)") from None


def _first_line(exc: BaseException) -> str:
    text = str(exc).strip()
    return text.splitlines()[0] if text else "no message"


def worker_addresses(client) -> list[str]:
    """The addresses of the workers the scheduler knows now."""
    return sorted(client.scheduler_info(n_workers=-1)["workers"])


def await_workers(client, address: str, seconds: float,
                  say: Callable[[str], None] | None = None) -> list[str]:
    """Wait up to ``seconds`` for at least one worker; the addresses of those connected.

    Says one line while waiting (if none is connected yet) and one with how
    many are. A ``time.sleep`` loop in this thread: Ctrl-C stops it.

    Raises
    ------
    ClusterFailure
        No worker joined in time.
    """
    say = say or (lambda line: None)
    workers = worker_addresses(client)
    if not workers:
        say(f"waiting up to {seconds:g} s (--wait-workers) for a worker to join {address} "
            f"(start one with: dask worker {address})")
        deadline = time.monotonic() + seconds
        while not workers and time.monotonic() < deadline:
            time.sleep(POLL)
            workers = worker_addresses(client)
    if not workers:
        raise ClusterFailure(f"--wait-workers: no worker joined {address} within {seconds:g} s "
                             f"(start one with: dask worker {address})")
    say(f"{len(workers)} worker{'s' if len(workers) != 1 else ''} connected to {address}")
    return workers


DISTRIBUTION = "formation-toolkit"

VERSION_PROBE = (f"(__import__('formation'), "
                 f"__import__('importlib.metadata').metadata.version({DISTRIBUTION!r}))[1]")
"""What :func:`check_workers` evaluates on every worker: import the toolkit, say its version."""


def check_workers(client, workers: list[str] | None = None) -> None:
    """Every worker imports the toolkit, at this process's version.

    Raises
    ------
    ClusterFailure
        Naming the first worker that cannot (its address and the module it misses).
    """
    from importlib.metadata import version as installed

    version = installed(DISTRIBUTION)
    answers = client.run(eval, VERSION_PROBE, workers=workers, on_error="return")
    for worker, answer in sorted(answers.items()):
        if isinstance(answer, ModuleNotFoundError):
            raise ClusterFailure(f"worker {worker} cannot import {answer.name or 'formation'} "
                                 f"(install formation-toolkit {version} there)")
        if isinstance(answer, BaseException):
            raise ClusterFailure(f"worker {worker} cannot import formation "
                                 f"({type(answer).__name__}: {_first_line(answer)})")
        if answer != version:
            raise ClusterFailure(f"worker {worker} runs formation {answer}, this process "
                                 f"{version} (install the same version on every worker)")
