"""The file of a composition's generated loop: written once, content-addressed, imported.

:func:`loop_module` writes the source of a composition's loop
(:func:`formation.engine.fast.generate.source`) to a file in the user's cache
directory and imports it. The file name covers the composition and its
layout's literal sizes (:mod:`formation.engine.fast.arrange`), the
source of every module whose code is compiled in (the plug-ins' kernel
modules and every Python file beside them, :mod:`formation.kernels`'
helpers, the generator and this module), and numba's, numpy's and Python's
versions; numba's disk cache then keys the compiled code on that file. A
file lock serialises the first compile of a file across processes: the
second process loads what the first compiled.
"""

from __future__ import annotations

import hashlib
import importlib.util
import os
import sys
from contextlib import contextmanager
from pathlib import Path

from formation.kernels import Layout
from formation.engine.fast.arrange import arrange
from formation.engine.fast.compose import Slot
from formation.engine.fast.generate import source

#: modules compiled into every loop besides the plug-ins' kernel modules
_SUPPORT = ("formation.kernels.npmath", "formation.kernels.jit", "formation.engine.fast.atomics")


def cache_dir() -> Path:
    """``FORMATION_CACHE_DIR``, else ``$XDG_CACHE_HOME/formation`` (``~/.cache/formation``)."""
    explicit = os.environ.get("FORMATION_CACHE_DIR")
    if explicit:
        return Path(explicit)
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return Path(base) / "formation"


def _sources(modules) -> list[Path]:
    """The files whose code may be compiled in: each module's file and every Python file
    beside it (the helpers a kernel module imports from its own package)."""
    files = set()
    for name in modules:
        spec = importlib.util.find_spec(name)
        if spec is None or not spec.origin:
            raise ImportError(f"no module {name}")
        origin = Path(spec.origin)
        files.add(origin)
        files.update(origin.parent.glob("*.py"))
    return sorted(files)


def digest(slots: list[Slot], text: str) -> str:
    """sha256 of the source, every module compiled into it, and the versions involved."""
    import numba
    import numpy

    modules = sorted({path.split(":")[0] for s in slots for path in s.kernels.paths().values()}
                     | set(_SUPPORT) | {__name__})
    h = hashlib.sha256(text.encode())
    for path in _sources(modules):
        h.update(str(path).encode() + b"\0" + path.read_bytes() + b"\0")
    h.update(f"numba {numba.__version__} numpy {numpy.__version__} "
             f"python {sys.version}".encode())
    return h.hexdigest()[:24]


@contextmanager
def _locked(path: Path):
    """An exclusive lock on ``path`` (POSIX ``flock``; elsewhere none)."""
    try:
        import fcntl
    except ImportError:  # pragma: no cover - not POSIX
        yield
        return
    with open(path, "a+b") as handle:
        fcntl.flock(handle, fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(handle, fcntl.LOCK_UN)


_MODULES: dict[str, object] = {}
#: composition (:meth:`formation.engine.fast.arrange.Arrangement.key`: every written-out
#: slot's and obstacle group's kernels and reads, the literal sizes; the step order) -> module
_BY_COMPOSITION: dict[tuple, object] = {}


def loop_module(slots: list[Slot], order: str, layout: Layout):
    """The imported generated module of this composition for ``layout`` (written on first use).

    Layouts whose counts the loop reads at run time (beyond the thresholds of
    :mod:`formation.engine.fast.arrange`) share one module: the same source, the same file.

    Returns the module; ``module.LOCK`` is the path of its lock file (held around a first
    compile).
    """
    composition = (arrange(slots, layout).key(), order)
    if composition in _BY_COMPOSITION:     # the source and its digest once per process
        return _BY_COMPOSITION[composition]
    text = source(slots, order, layout)
    key = digest(slots, text)
    if key in _MODULES:
        _BY_COMPOSITION[composition] = _MODULES[key]
        return _MODULES[key]
    directory = cache_dir() / "loops"
    directory.mkdir(parents=True, exist_ok=True)
    path = directory / f"loop_{key}.py"
    with _locked(directory / f"loop_{key}.lock"):
        if not path.exists() or path.read_text() != text:
            partial = path.with_suffix(f".{os.getpid()}.tmp")
            partial.write_text(text)
            os.replace(partial, path)
    module = import_file(path)
    _MODULES[key] = module
    _BY_COMPOSITION[composition] = module
    return module


def import_file(path) -> object:
    """The generated module at ``path`` (``loop_KEY.py``), imported as ``formation_loop_KEY``;
    ``module.LOCK`` is the path of its lock file."""
    path = Path(path)
    key = path.stem.removeprefix("loop_")
    name = f"formation_loop_{key}"
    spec = importlib.util.spec_from_file_location(name, path)
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module
    spec.loader.exec_module(module)
    module.LOCK = path.with_name(f"loop_{key}.lock")
    return module


locked = _locked
