"""The frame: how the driver hands one candidate's arrays to the step loop.

The step loop is compiled apart from the driver, as a C callback
(``step_address`` in every generated module), so that a first compile can
build the two at once, in two processes (:mod:`formation.engine.fast.aside`). The
driver cannot pass numba arrays to it; it writes each array's address and
shape into one int64 array, the frame, and calls the loop's address with
the frame's (:func:`formation.engine.fast.atomics.call_step`, once per candidate).
The loop makes views of the same memory (:func:`formation.engine.fast.atomics.view`),
C-contiguous arrays of the same types, so its code and its numbers are
those of a loop that took the arrays themselves.

Each array has a row of :data:`ROW` int64: its address, then its shape (up
to three dimensions). After the rows: the power loop's address (the first
item of the power workspace) and the failed check, which the loop writes.

The driver passes the arrays themselves beside the frame (``owners`` of
:func:`~formation.engine.fast.atomics.call_step`), so that none is freed while
the loop runs. An exception inside the loop (the built-in kernels raise
none; a third party's may) cannot propagate through the C callback: numba
reports it to :data:`sys.unraisablehook` and returns. The driver writes
:data:`UNFINISHED` where the loop writes its failed check, so that such a
candidate is never taken for one that ran: its metrics are not read and no
other candidate starts (:mod:`formation.engine.fast.raised`).
"""

from __future__ import annotations

import math

#: int64 per array in the frame: address, shape[0], shape[1], shape[2]
ROW = 4

#: the failed check's slot before the loop writes it (a check's index, or -1, after)
UNFINISHED = -2

#: the step loop's arrays in the order of their rows: (name in the loop, dimensions, dtype,
#: the driver's expression for it)
ARRAYS = (
    ("gains_b", 2, "float64", "gains[b]"),
    ("fpar", 1, "float64", "fpar"),
    ("ipar", 1, "int64", "ipar"),
    ("state", 3, "float64", "state"),
    ("sat", 2, "bool_", "sat"),
    ("leader", 2, "float64", "leader"),
    ("od", 2, "float64", "od"),
    ("odir", 3, "float64", "odir"),
    ("radii", 1, "float64", "radii"),
    ("passed", 1, "bool_", "passed"),
    ("power_work", 1, "float64", "pw[1]"),
    ("power_call", 1, "int64", "pw[2]"),
    ("sum_stack", 2, "int64", "sw[0]"),
    ("sum_left", 1, "float64", "sw[1]"),
    ("data", 1, "float64", "data"),
    ("tune", 1, "float64", "tune"),
    ("state_all", 1, "float64", "state_all"),
    ("scratch_all", 1, "float64", "scratch_all"),
    ("offs", 2, "int64", "offs"),
)
#: the safety filter's record (2, 4, A), in compositions with a filter
FILTER = ("flt", 3, "float64", "flt")
#: each obstacle's distance from the leader (O,), in compositions whose obstacles run in
#: loops (:mod:`formation.engine.fast.arrange`): measured by kind, reduced in the scenario's order
LEAD = ("lead", 1, "float64", "lead")
#: the optional rows by name, in the order they follow :data:`ARRAYS`
OPTIONAL = {"flt": FILTER, "lead": LEAD}


def _extras(extra) -> tuple[str, ...]:
    """The optional rows' names: ``extra`` a tuple of names of :data:`OPTIONAL`, or a bool
    (whether the filter's record is there)."""
    if isinstance(extra, bool):
        return ("flt",) if extra else ()
    return tuple(name for name in OPTIONAL if name in extra)


def arrays(extra=()) -> tuple:
    """The rows of a composition's frame: :data:`ARRAYS` and the optional ``extra`` rows
    (names of :data:`OPTIONAL`, or a bool: the filter's record)."""
    return ARRAYS + tuple(OPTIONAL[name] for name in _extras(extra))


def power_loop_slot(extra=()) -> int:
    """Where the power loop's address goes: right after the rows."""
    return ROW * len(arrays(extra))


def reason_slot(extra=()) -> int:
    """Where the loop writes the failed check (or -1)."""
    return power_loop_slot(extra) + 1


def size(extra=()) -> int:
    """int64 in the frame: the rows, the power loop, the failed check."""
    return reason_slot(extra) + 1


def fill(extra=(), indent: str = "    ") -> list[str]:
    """The driver's lines writing the frame (``frame``, int64) of candidate ``b``."""
    lines = [f"{indent}frame = _zeros_int({size(extra)})"]
    for row, (_, _, _, expression) in enumerate(arrays(extra)):
        lines.append(f"{indent}_put(frame, {row * ROW}, {expression})")
    lines.append(f"{indent}frame[{power_loop_slot(extra)}] = pw[0]")
    lines.append(f"{indent}frame[{reason_slot(extra)}] = {UNFINISHED}")
    return lines


def owners(extra=()) -> str:
    """The tuple of the driver's arrays (and tuples of arrays) the rows point into, kept
    alive over the loop's call: each row's expression without its index, once."""
    names = dict.fromkeys(expression.split("[")[0]
                          for _, _, _, expression in arrays(extra))
    return "(" + ", ".join(names) + ")"


def layout_shapes(agents, dim: int, obstacles) -> dict[str, tuple]:
    """The shapes of the step loop's arrays a composition's layout fixes, by their names in the
    loop: numbers where the layout writes them in as literals, else the expressions the
    driver allocates them by (``agents``, ``obstacles``: an int, or the driver's expression
    for the count read at run time, e.g. ``"n_agents"``).

    The step loop views an array whose shape is all numbers with those numbers, not the
    frame's shape slots: with the agent count and the dimension known to the compiler, LLVM
    unrolls the loops over agents and over components, and the kernels' ``shape[1] == 3``
    branches fold away (the numbers bit-identical; docs/architecture.md, "The compiled
    path"). Such a loop serves one layout; the driver allocates by the same numbers and
    refuses initial states of another shape. Beyond the thresholds of
    :mod:`formation.engine.fast.arrange` the counts are read at run time instead, and one
    loop serves every count.
    """
    return {"state": (6, agents, dim), "sat": (2, agents), "leader": (4, dim),
            "od": (obstacles, agents), "odir": (obstacles, agents, dim),
            "radii": (obstacles,), "passed": (obstacles,), "flt": (2, 4, agents),
            "lead": (obstacles,)}


def literal(shapes: dict) -> dict[str, tuple[int, ...]]:
    """The entries of ``shapes`` (:func:`layout_shapes`) that are numbers only: the arrays the
    step loop views by literal shapes."""
    return {name: shape for name, shape in shapes.items()
            if all(isinstance(n, int) for n in shape)}


def allocate(name: str, shapes: dict, indent: str = "    ") -> str:
    """The driver's line allocating the loop's array ``name`` (zeros) in its layout shape
    (:func:`layout_shapes`: numbers, or the driver's expressions of run-time counts)."""
    dtype = next(d for n, _, d, _ in ARRAYS + tuple(OPTIONAL.values()) if n == name)
    zeros = "_zeros_bool" if dtype == "bool_" else "_zeros"
    shape = shapes[name]
    if all(isinstance(n, int) for n in shape):
        size = str(math.prod(shape))
    else:
        size = " * ".join(f"({n})" if isinstance(n, str) else str(n) for n in shape)
    dims = ", ".join(str(n) for n in shape)
    return (f"{indent}{name} = {zeros}({size})" if len(shape) == 1
            else f"{indent}{name} = {zeros}({size}).reshape(({dims}))")


def read(extra, shapes: dict, indent: str = "    ") -> list[str]:
    """The step loop's lines making its arrays (and ``pw``, ``sw``) from ``frame``; an array
    named in ``shapes`` (numbers only: :func:`literal` of :func:`layout_shapes`) gets that
    shape, the others the frame's. ``extra``: the optional rows (:func:`arrays`)."""
    lines = [f"{indent}frame = _view(frame_pointer, ({size(extra)},), np.int64)"]
    for row, (name, dims, dtype, _) in enumerate(arrays(extra)):
        at = row * ROW
        numbers = ([str(n) for n in shapes[name]] if name in shapes
                   else [f"frame[{at + 1 + d}]" for d in range(dims)])
        shape = ", ".join(numbers)
        lines.append(f"{indent}{name} = _view(frame[{at}], ({shape},), np.{dtype})")
    lines += [f"{indent}pw = (frame[{power_loop_slot(extra)}], power_work, power_call)",
              f"{indent}sw = (sum_stack, sum_left)"]
    return lines
