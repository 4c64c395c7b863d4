"""A kernel that raises: its exception as a :class:`~formation.errors.PluginFailure`.

The built-in kernels raise nothing, but a third party's may (``raise`` in
an ``njit`` function is allowed). Raised in the driver, the exception
reaches :func:`formation.fast.drivers.run` like any Python exception
(from a worker thread, :func:`formation.fast.drivers._drive` carries it
over). Raised in the step loop, a C callback, it cannot propagate: numba
hands it to :data:`sys.unraisablehook` (which would only print it) and the
callback returns; the loop's frame then still says
:data:`~formation.fast.frame.UNFINISHED`. :class:`capture` takes those
exceptions while a batch runs, and :func:`failure` names the component
whose kernel raised, as the numpy path names the plug-in it was calling.
"""

from __future__ import annotations

import sys
import threading

from ..errors import PluginFailure

#: where each role sits in a scenario, and its registry group (as the numpy path names them)
_GROUPS = {"dynamics": "dynamics", "term": "terms", "filter": "filters",
           "schedule": "schedules", "leader": "leaders", "obstacle": "obstacles",
           "limits": "limits", "check": "checks", "settling": "metrics", "metric": "metrics"}

#: how numba names the object of an exception raised in a compiled callback
_NUMBA_OBJECT = "<numba."

_lock = threading.Lock()
_active: list["capture"] = []
_previous_hook = None


class capture:
    """While active, exceptions numba raised in a compiled callback go to ``errors``.

    Other unraisable exceptions, and every one outside a capture, go to the
    hook that was installed before. Captures may nest or overlap (threads);
    each active one receives every callback exception.
    """

    def __init__(self):
        self.errors: list[BaseException] = []

    def __enter__(self) -> "capture":
        global _previous_hook
        with _lock:
            if not _active:
                _previous_hook = sys.unraisablehook
                sys.unraisablehook = _hook
            _active.append(self)
        return self

    def __exit__(self, *exc_info) -> None:
        with _lock:
            _active.remove(self)
            if not _active:
                sys.unraisablehook = _previous_hook


def _hook(unraisable) -> None:
    target = unraisable.object
    with _lock:
        takers = list(_active) if isinstance(target, str) and target.startswith(_NUMBA_OBJECT) else []
        previous = _previous_hook
    if not takers:
        (previous or sys.__unraisablehook__)(unraisable)
        return
    error = unraisable.exc_value
    if error is not None and unraisable.exc_traceback is not None:
        error = error.with_traceback(unraisable.exc_traceback)
    for taker in takers:
        if len(taker.errors) < 8:       # a batch's every candidate may raise the same
            taker.errors.append(error)


def failure(slots, error: BaseException | None) -> PluginFailure:
    """``error``, raised by a kernel, as a failure naming the component it belongs to.

    Parameters
    ----------
    slots : list of formation.fast.compose.Slot
        The composition that ran.
    error : BaseException or None
        What a kernel raised (``None``: the step loop stopped and numba
        reported nothing, e.g. under a foreign unraisable hook).
    """
    if error is None:
        return PluginFailure("the compiled step loop", "a kernel", "no component",
                             "stopped without an exception numba reported (see stderr)")
    what = f"{type(error).__name__}: {error}".splitlines()[0]
    frames = _frames(error)
    slot = _owner(slots, frames)
    if slot is None:
        where = f"{frames[0][0]}:{frames[0][2]}" if frames else "an unknown place"
        function = frames[0][1] if frames else "a kernel"
        return PluginFailure("the compiled loop", f"{function} at {where}", "no component's kernels",
                             what)
    name = getattr(slot.component, "name", "") or type(slot.component).__name__
    return PluginFailure(_place(slots, slot), name, None, what, group=_GROUPS[slot.role])


def _frames(error: BaseException) -> list[tuple[str, str, int]]:
    """(file, function, line) of ``error``'s traceback, innermost first."""
    frames, tb = [], error.__traceback__
    while tb is not None:
        code = tb.tb_frame.f_code
        frames.append((code.co_filename, code.co_name, tb.tb_lineno))
        tb = tb.tb_next
    return frames[::-1]


def _owner(slots, frames):
    """The slot whose kernel (or, failing that, whose kernels' file alone) a frame is in."""
    functions, files = {}, {}
    for slot in slots:
        for path in slot.kernels.paths().values():
            module_name, _, function = path.partition(":")
            code = _code(sys.modules.get(module_name), function)
            if code is not None:
                functions.setdefault((code.co_filename, code.co_name), slot)
                files.setdefault(code.co_filename, set()).add(id(slot))
    by_id = {id(slot): slot for slot in slots}
    for filename, function, _ in frames:
        if (filename, function) in functions:
            return functions[filename, function]
    for filename, _, _ in frames:
        owners = files.get(filename, set())
        if len(owners) == 1:
            return by_id[next(iter(owners))]
    return None


def _code(module, function: str):
    target = getattr(module, function, None)
    target = getattr(target, "py_func", target)
    return getattr(target, "__code__", None)


def _place(slots, slot) -> str:
    """``slot``'s place as the numpy path names it (``controller.terms.swirl``, ``metrics[0]``)."""
    if slot.role in ("term", "filter"):
        return slot.label if slot.label.startswith("controller.") else f"controller.{slot.label}"
    if slot.role == "schedule":
        return "controller.schedule"
    if slot.role == "metric":
        metrics = [s for s in slots if s.role == "metric"]
        return f"metrics[{next(i for i, s in enumerate(metrics) if s is slot)}]"
    return slot.label
