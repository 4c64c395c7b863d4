"""A kernel that raises: the exception, and the component it belongs to.

The built-in kernels raise nothing, but a third party's may (``raise`` in
an ``njit`` function is allowed). Raised in the driver, the exception
reaches :func:`formation.engine.fast.drivers.run` like any Python exception
(from a worker thread, :func:`formation.engine.fast.drivers._drive` carries it
over). Raised in the step loop, a C callback, it cannot propagate: numba
hands it to :data:`sys.unraisablehook` (which would only print it) and the
callback returns; the loop's frame then still says
:data:`~formation.engine.fast.frame.UNFINISHED`. :class:`CallbackErrors` takes
those reports from a run's own threads while it runs.

Which component raised is told best by the numpy backend, whose methods
the kernels mirror (the drivers re-run the first failed candidate on it);
:func:`failure` names it from the traceback when numpy does not raise.
"""

from __future__ import annotations

import sys
import threading

from formation.errors import PluginFailure

#: where each role sits in a scenario, and its registry group (as the numpy path names them)
_GROUPS = {"dynamics": "dynamics", "term": "terms", "filter": "filters",
           "schedule": "schedules", "leader": "leaders", "obstacle": "obstacles",
           "limits": "limits", "check": "checks", "settling": "metrics", "metric": "metrics"}

#: how numba names the object of an exception raised in a compiled callback
_NUMBA_OBJECT = "<numba."

#: reports kept per run (every candidate of a batch may raise the same)
KEPT = 8

_lock = threading.Lock()
_active: list["CallbackErrors"] = []
_previous_hook = None


class CallbackErrors:
    """While active, exceptions numba reports from a compiled callback on this run's threads.

    The thread that enters is the run's; a worker thread joins with
    :meth:`adopt`. Reports from other threads, and other unraisable
    exceptions, go to the hook that was installed before. Runs on several
    Python threads at once each keep their own.

    Attributes
    ----------
    errors : list of BaseException
        The first :data:`KEPT` reports, with numba's traceback (the raise site).
    """

    def __init__(self):
        self.errors: list[BaseException] = []
        self._threads: set[int] = set()

    def adopt(self) -> None:
        """Count the calling thread as this run's."""
        with _lock:
            self._threads.add(threading.get_ident())

    def leave(self) -> None:
        """The calling thread is no longer this run's (a thread's id may be reused)."""
        with _lock:
            self._threads.discard(threading.get_ident())

    def __enter__(self) -> "CallbackErrors":
        global _previous_hook
        with _lock:
            if not _active:
                _previous_hook = sys.unraisablehook
                sys.unraisablehook = _hook
            _active.append(self)
            self._threads.add(threading.get_ident())
        return self

    def __exit__(self, *exc_info) -> None:
        with _lock:
            _active.remove(self)
            if not _active and sys.unraisablehook is _hook:   # keep a hook set meanwhile
                sys.unraisablehook = _previous_hook


def _hook(unraisable) -> None:
    """``sys.unraisablehook`` while a run is active: a report from a run's thread to its run."""
    ident = threading.get_ident()
    target = unraisable.object
    with _lock:
        owner = None
        if isinstance(target, str) and target.startswith(_NUMBA_OBJECT):
            owner = next((run for run in _active if ident in run._threads), None)
        previous = _previous_hook
    if owner is None:
        (previous or sys.__unraisablehook__)(unraisable)
        return
    error = unraisable.exc_value
    if error is not None and unraisable.exc_traceback is not None:
        error = error.with_traceback(unraisable.exc_traceback)
    if error is not None and len(owner.errors) < KEPT:
        owner.errors.append(error)


def failure(slots, error: BaseException | None) -> PluginFailure | None:
    """``error``, raised by a kernel, as a failure naming the component whose kernel raised.

    Parameters
    ----------
    slots : list of formation.engine.fast.compose.Slot
        The composition that ran.
    error : BaseException or None
        What a kernel raised, with numba's traceback (its innermost frame
        is the raise site); ``None``: numba reported nothing.

    Returns
    -------
    PluginFailure or None
        ``None`` when the raise site is not one component's kernel (a
        helper a kernel calls, a kernel two components share, or no
        kernel at all).
    """
    if error is None:
        return None
    site = _raise_site(error)
    slot = None if site is None else _owner(slots, site[0], site[1])
    if slot is None:
        return None
    name = getattr(slot.component, "name", "") or type(slot.component).__name__
    return PluginFailure(_place(slots, slot), name, None, describe(error),
                         group=_GROUPS[slot.role])


def unplaced(error: BaseException | None) -> PluginFailure:
    """A failure of a kernel no component can be named for: the raise site in its message."""
    if error is None:
        return PluginFailure("the compiled step loop", "a kernel", "unknown",
                             "stopped without an exception numba reported (see stderr)")
    site = _raise_site(error)
    where = "" if site is None else f" (raised at {site[0]}:{site[2]} in {site[1]})"
    return PluginFailure("the compiled loop", "a kernel", "unknown", describe(error) + where)


def describe(error: BaseException) -> str:
    """``Type: message``, its first line."""
    return f"{type(error).__name__}: {error}".splitlines()[0]


def _raise_site(error: BaseException) -> tuple[str, str, int] | None:
    """(file, function, line) of the innermost frame of ``error``'s traceback (numba's holds
    only the raise site), or ``None`` without a traceback."""
    tb = error.__traceback__
    if tb is None:
        return None
    while tb.tb_next is not None:
        tb = tb.tb_next
    return tb.tb_frame.f_code.co_filename, tb.tb_frame.f_code.co_name, tb.tb_lineno


def _owner(slots, filename: str, function: str):
    """The one slot with a kernel whose code is ``function`` in ``filename``, or ``None``
    (none, or several)."""
    owners = [slot for slot in slots
              if any(_site(path) == (filename, function) for path in slot.kernels.paths().values())]
    return owners[0] if len(owners) == 1 else None


def _site(path: str) -> tuple[str, str] | None:
    """(file, function name) of the kernel at ``"module:function"`` (a numba dispatcher's
    Python function's code), or ``None`` if its module is not imported."""
    module_name, _, function = path.partition(":")
    target = getattr(sys.modules.get(module_name), function, None)
    code = getattr(getattr(target, "py_func", target), "__code__", None)
    return None if code is None else (code.co_filename, code.co_name)


def _place(slots, slot) -> str:
    """``slot``'s place as the numpy path names it (``controller.terms.swirl``, ``metrics[0]``)."""
    if slot.role in ("term", "schedule"):         # the filter's label says controller already
        return f"controller.{slot.label}"
    if slot.role == "metric":
        metrics = [s for s in slots if s.role == "metric"]
        return f"metrics[{next(i for i, s in enumerate(metrics) if s is slot)}]"
    return slot.label
