"""The step loop of one composition, generated as Python source and compiled by numba.

:func:`source` writes the source of a composition's loop: only the
components it uses, each kernel called directly (no kind switches, no
function pointers), its phases spliced into one step loop
(:mod:`formation.engine.fast.splice`). :mod:`formation.engine.fast.loopfile` writes it to
a content-addressed file and imports it.

The generated module defines ``run_batch`` (the driver, see
:mod:`formation.engine.fast.drivers`: one call, or one per thread) over
``simulate_one``, one candidate from its first step to its stop, as the
numpy engine runs it; ``simulate_one`` calls the step loop ``_run``, a C
callback compiled apart (``step_address``), on a frame of the candidate's
arrays (:mod:`formation.engine.fast.frame`).
"""

from __future__ import annotations

import re

from formation.engine.fast import frame
from formation.kernels import Layout
# ipar's and out_ints' slots, read here and by formation.engine.fast.drivers through this module
from formation.engine.fast.arrange import (I_HAS_CAP, I_OBSTACLES, I_POW_LOOP, I_STEP_LOOP,  # noqa: F401
                                           I_STEPS, N_I, Arrangement, arrange)
from formation.engine.fast.compose import Slot
from formation.engine.fast.context import context_phase
from formation.engine.fast.driver_source import (O_REASON, O_SETTLED, O_STEPS, flt as _flt,  # noqa: F401
                                                 simulate_one, slices as _slices, drivers)
from formation.engine.fast.splice import Phase, splice_calls

#: slots of the scalar arrays passed to every generated loop (``ipar``'s: arrange.I_*)
F_DT, F_CAP = 0, 1
N_F = 2

# -- the source ---------------------------------------------------------------------

class _Names:
    """Variable names of the generated code, per phase."""

    CONTROL = {"t": "t", "dt": "dt", "positions": "r", "velocities": "v",
               "leader_position": "rl", "leader_velocity": "vl", "obstacle_distance": "od",
               "obstacle_direction": "odir", "obstacle_radius": "radii",
               "leader_obstacle_distance": "lod", "leader_passed": "lp",
               "power_workspace": "pw", "sum_workspace": "sw"}
    OBSERVE = {**CONTROL, "mode": "mode", "acceleration": "a", "saturated": "sat0",
               "closest_pair_distance": "closest", "min_clearance": "clearance",
               "filter_active": "flt0[0]", "filter_change": "flt0[1]",
               "filter_infeasibility": "flt0[2]", "barrier": "flt0[3, 0]"}


def _reads(slot: Slot, k: int, reads, names: dict) -> str:
    own = {"state": f"S{k}", "scratch": f"W{k}"}
    return "".join(", " + own.get(r, names.get(r, r)) for r in reads)


def _imports(arrangement: Arrangement) -> tuple[list[str], dict]:
    """Import lines of every kernel, and (column, role) -> local name for the written-out
    slots, (``"g<group>"``, role) -> local name for the obstacle groups."""
    lines, local = [], {}
    owners = [(k, f"k{k}_", arrangement.slots[k]) for k in range(arrangement.fixed)]
    owners += [(f"g{g}", f"g{g}_", arrangement.slots[group.first])
               for g, group in enumerate(arrangement.groups)]
    for owner, prefix, slot in owners:
        for role, path in sorted(slot.kernels.paths().items()):
            module, function = path.split(":")
            lines.append(f"from {module} import {function} as {prefix}{role}")
            local[owner, role] = prefix + role
    return lines, local


_VIEW = re.compile(r"^    ([DTSW]\d+) = \w+\[offs\[")


def _drop_unused_views(text: str) -> str:
    """Each function's slot views that nothing in the function reads (less to compile)."""
    blocks = re.split(r"(?m)^(?=@compiled|def )", text)
    kept = []
    for block in blocks:
        lines = block.split("\n")
        views = {m.group(1): n for n, line in enumerate(lines) if (m := _VIEW.match(line))}
        rest = "\n".join(line for n, line in enumerate(lines) if n not in views.values())
        unused = {n for name, n in views.items() if not re.search(rf"\b{name}\b", rest)}
        kept.append("\n".join(line for n, line in enumerate(lines) if n not in unused))
    return "".join(kept)


def _control(slots, local, dim) -> list[Phase]:
    names = _Names.CONTROL
    terms = [k for k, s in enumerate(slots) if s.role == "term"]
    limits = next(k for k, s in enumerate(slots) if s.role == "limits")
    schedule = next(k for k, s in enumerate(slots) if s.role == "schedule")
    select = ["def _select(t, dt, r, v, rl, vl, od, odir, radii, lod, lp, pw, sw):",
              f"    return {local[schedule, 'select']}(D{schedule}, T{schedule}"
              f"{_reads(slots[schedule], schedule, slots[schedule].kernels.reads, names)})"]
    out = [f"def _control(mode, t, dt, r, v, rl, vl, od, odir, radii, lod, lp, G, acc, sat, pw, "
           f"sw{_flt(slots)}):"]
    for k in terms:
        if (k, "prepare") in local:
            reads = _reads(slots[k], k, slots[k].kernels.prepare_reads, names)
            out.append(f"    {local[k, 'prepare']}(D{k}, T{k}{reads})")
    out += ["    for i in range(r.shape[0]):"]
    if not terms:
        out.append("        ax = ay = az = 0.0")
    row = 0
    for n, k in enumerate(terms):
        reads = _reads(slots[k], k, slots[k].kernels.reads, names)
        gains = "".join(f"G[{row + g}, mode], " for g in range(len(slots[k].gains)))
        row += len(slots[k].gains)
        call = f"{local[k, 'accelerate']}(i, {gains}D{k}, T{k}{reads})"
        if n == 0:
            out.append(f"        ax, ay, az = {call}")
        else:
            out += [f"        px, py, pz = {call}",
                    "        ax = ax + px", "        ay = ay + py"]
            if dim == 3:
                out.append("        az = az + pz")
    az = "az" if dim == 3 else "0.0"
    filtered = [k for k, s in enumerate(slots) if s.role == "filter"]
    if filtered:
        out += _filter_lines(slots, local, filtered[0], limits, dim)
    out += [f"        ax, ay, az, clipped = {local[limits, 'limit']}(D{limits}, T{limits}, ax, ay, "
            f"{az})",
            "        acc[i, 0] = ax", "        acc[i, 1] = ay"]
    if filtered:
        out += _change_lines(local, limits, dim)
    if dim == 3:
        out.append("        acc[i, 2] = az")
    out.append("        sat[i] = clipped")
    return [Phase(select), Phase(out)]


def _filter_lines(slots, local, k, limits, dim) -> list[str]:
    """The filter on agent ``i``'s nominal command (the terms' sum)."""
    reads = _reads(slots[k], k, slots[k].kernels.reads, _Names.CONTROL)
    nz = "az" if dim == 3 else "0.0"
    changed = "ax != nx or ay != ny" + (" or az != nz" if dim == 3 else "")
    return [f"        nx, ny, nz = ax, ay, {nz}",
            f"        ax, ay, az, infeasible, lowest = {local[k, 'apply']}(i, D{k}, T{k}{reads}, "
            f"nx, ny, nz)",
            f"        active = {changed}",
            "        flt[0, i] = 1.0 if active else 0.0",
            "        flt[2, i] = infeasible",
            "        flt[3, 0] = lowest if i == 0 else nan_min(flt[3, 0], lowest)"]


def _change_lines(local, limits, dim) -> list[str]:
    """What the filter changed of what agent ``i`` gets (after the limits), as numpy's norm."""
    out = ["        change = 0.0",
           "        if active:",
           f"            lx, ly, lz, unused = {local[limits, 'limit']}(D{limits}, T{limits}, nx, "
           f"ny, nz)",
           "            s = 0.0",
           "            s += (ax - lx) * (ax - lx)",
           "            s += (ay - ly) * (ay - ly)"]
    if dim == 3:
        out.append("            s += (az - lz) * (az - lz)")
    return out + ["            change = math.sqrt(s)", "        flt[1, i] = change"]


def _propagate(slots, local) -> list[Phase]:
    dyn = next(k for k, s in enumerate(slots) if s.role == "dynamics")
    limits = next(k for k, s in enumerate(slots) if s.role == "limits")
    return [Phase(["def _propagate(dt, r, v, a, rn, vn):",
                   f"    {local[dyn, 'step']}(D{dyn}, T{dyn}, S{dyn}, dt, r, v, a, rn, vn)",
                   f"    {local[limits, 'limit_speed']}(D{limits}, T{limits}, vn)"])]


def _observe(slots, local) -> list[Phase]:
    names = _Names.OBSERVE
    out = [f"def _observe(t, dt, mode, lp, lod, closest, clearance, r, v, rl, vl, a, sat0, od, "
           f"odir, radii, pw, sw, fpar, ipar{_flt(slots).replace('flt', 'flt0')}):",
           "    reason = -1"]
    checks = [k for k, s in enumerate(slots) if s.role == "check"]
    for c, k in enumerate(checks):
        reads = _reads(slots[k], k, slots[k].kernels.reads, names)
        word = "if" if c == 0 else "elif"
        out += [f"    {word} {local[k, 'failed']}(D{k}, T{k}{reads}):", f"        reason = {c}"]
    settling = next(k for k, s in enumerate(slots) if s.role == "settling")
    reads = _reads(slots[settling], settling, slots[settling].kernels.reads, names)
    out += [f"    {local[settling, 'update']}(D{settling}, T{settling}{reads})",
            f"    done = {local[settling, 'done']}(D{settling}, T{settling}, S{settling})",
            f"    partial = {local[settling, 'partial']}(D{settling}, T{settling}, S{settling})"]
    for k, slot in enumerate(slots):
        if slot.role == "metric":
            reads = _reads(slot, k, slot.kernels.reads, names)
            out.append(f"    {local[k, 'update']}(D{k}, T{k}{reads})")
    out += [f"    capped = ipar[{I_HAS_CAP}] == 1 and partial >= fpar[{F_CAP}]",
            "    return reason, reason >= 0 or done or capped"]
    return [Phase(out)]


_RUN_HEAD = '''
def _run(frame_pointer):
    """The step loop in the {order} order over the arrays of the frame at ``frame_pointer``
    (:mod:`formation.engine.fast.frame`); returns the observed steps, and writes the failed check
    (or -1) to the frame.

    ``state`` (6, A, D): positions, velocities, commands at step k, then at
    k+1; ``sat`` (2, A) and ``leader`` (4, D) likewise.
    """
{frame}
{views}
    r, v, a, r_nxt, v_nxt = state[0], state[1], state[2], state[3], state[4]
    rl, vl, rl_nxt, vl_nxt = leader[0], leader[1], leader[2], leader[3]
    dt = fpar[{F_DT}]
    t = 0 * dt
    lod, lp, closest, clearance = _context(t, r, rl, vl, od, odir, radii, passed, pw, sw)
    for step in range(ipar[{I_STEPS}]):
'''

#: paper order, step k: propagate k -> k+1 with u_k; choose the mode and u_{k+1} at k+1;
#: observe k; k+1 becomes k
_RUN_PAPER = '''        _propagate(dt, r, v, a, r_nxt, v_nxt)
        t_nxt = (step + 1) * dt
        lod_nxt, lp_nxt, closest_nxt, clearance_nxt = _context(
            t_nxt, r_nxt, rl_nxt, vl_nxt, od, odir, radii, passed, pw, sw)
        mode = _select(t_nxt, dt, r_nxt, v_nxt, rl_nxt, vl_nxt, od, odir, radii, lod_nxt,
                       lp_nxt, pw, sw)
        _control(mode, t_nxt, dt, r_nxt, v_nxt, rl_nxt, vl_nxt, od, odir, radii, lod_nxt,
                 lp_nxt, gains_b, state[5], sat[1], pw, sw{flt1})
        reason, stop = _observe(t, dt, mode, lp, lod, closest, clearance, r, v, rl, vl, a,
                                sat[0], od, odir, radii, pw, sw, fpar, ipar{flt0})
        if stop:
            frame[{REASON}] = reason
            return step + 1
        _advance(state, sat, leader, True){advance_flt}
        lod, lp, closest, clearance = lod_nxt, lp_nxt, closest_nxt, clearance_nxt
        t = t_nxt
    frame[{REASON}] = -1
    return ipar[{I_STEPS}]
'''

#: standard order, step k: (unless k = 0) propagate k-1 -> k with u_{k-1}; choose the mode
#: and u_k at k; observe k
_RUN_STANDARD = '''        if step > 0:
            _propagate(dt, r, v, a, r_nxt, v_nxt)
            t = step * dt
            _advance(state, sat, leader, False)
            lod, lp, closest, clearance = _context(t, r, rl, vl, od, odir, radii, passed, pw,
                                                   sw)
        mode = _select(t, dt, r, v, rl, vl, od, odir, radii, lod, lp, pw, sw)
        _control(mode, t, dt, r, v, rl, vl, od, odir, radii, lod, lp, gains_b, state[2],
                 sat[0], pw, sw{flt0})
        reason, stop = _observe(t, dt, mode, lp, lod, closest, clearance, r, v, rl, vl, a,
                                sat[0], od, odir, radii, pw, sw, fpar, ipar{flt0})
        if stop:
            frame[{REASON}] = reason
            return step + 1
    frame[{REASON}] = -1
    return ipar[{I_STEPS}]
'''


_HEADER = '''"""Generated by formation.engine.fast.generate for one composition: do not edit.

{description}
"""
import math

import numpy as np

from formation.engine.fast.atomics import (DRIVER_CACHED, ONE_RUN_INLINE, STEP_CALLBACK,
                                    STEP_SIGNATURE, advance as _advance,
                                    advance_rows as _advance_rows, call_step as _call_step,
                                    compiled, fetch_add,
                                    power_workspace as _power_workspace, put as _put,
                                    scalar_loops as _scalar_loops, view as _view,
                                    zeros as _zeros, zeros_bool as _zeros_bool,
                                    zeros_int as _zeros_int)
from formation.kernels.neighbours import (CELL_LIST_MIN_AGENTS as _CELL_MIN,
                                          cell_list_floats as _cell_list_floats,
                                          closest_squared as _closest_squared)
from formation.kernels.npmath import nan_min
'''

_STEP_ADDRESS = '''
_STEP = []


def step_address():
    """The address of the compiled step loop ``_run``: loaded from numba's disk cache, else
    compiled (:mod:`formation.engine.fast.aside` compiles it in a second process meanwhile); once
    per process, under numba's compiler lock with LLVM's loop vectorizer off."""
    if not _STEP:
        from numba import cfunc

        with _scalar_loops():
            if not _STEP:
                _STEP.append(cfunc(STEP_SIGNATURE, **STEP_CALLBACK)(_run))
    return _STEP[0].address
'''


def source(slots: list[Slot], order: str, layout: Layout) -> str:
    """The generated module's source for ``slots`` in step ``order`` for ``layout``.

    ``slots`` as :func:`~formation.engine.fast.compose.compose` gives them, or in an
    arrangement's order (:func:`formation.engine.fast.arrange.arrange`: the same source).
    The shapes :func:`~formation.engine.fast.arrange.arrange` keeps literal are written in
    (:func:`frame.layout_shapes`); obstacles beyond its threshold run in group loops.
    """
    arrangement = arrange(slots, layout)
    slots = arrangement.slots
    dim = layout.dim
    agents = layout.agents if arrangement.literal_agents else "n_agents"
    shapes = frame.layout_shapes(agents, dim, "n_obs" if arrangement.looped else layout.obstacles)
    imports, local = _imports(arrangement)
    parts = [_HEADER.format(description=_description(arrangement)), *imports, "", ""]
    # each builder writes its phases as functions, whose bodies are spliced into the step
    # loop where it calls them (formation.engine.fast.splice)
    phases = (context_phase(arrangement, local, dim) + _control(slots, local, dim)
              + _propagate(slots, local) + _observe(slots, local))
    body = _RUN_PAPER if order == "paper" else _RUN_STANDARD
    extra = _extras(arrangement)
    has = "flt" in extra
    calls = dict(flt0=", flt[0]" if has else "",
                 flt1=", flt[1]" if has else "",
                 advance_flt="\n        _advance_rows(flt)" if has else "")
    run = (_RUN_HEAD + body).format(order=order, F_DT=F_DT, I_STEPS=I_STEPS,
                                    REASON=frame.reason_slot(extra),
                                    frame="\n".join(frame.read(extra, frame.literal(shapes))),
                                    views="\n".join(_slices(range(arrangement.fixed))), **calls)
    parts.append(splice_calls(run, {p.name: p for p in phases}))
    parts += [""] + simulate_one(arrangement, local, shapes, extra)
    parts.append(drivers(arrangement))
    parts.append(_STEP_ADDRESS)
    return _drop_unused_views("\n".join(parts))


def _extras(arrangement: Arrangement) -> tuple[str, ...]:
    """The frame's optional rows (:data:`frame.OPTIONAL`) this composition's loop reads."""
    return (("flt",) if _flt(arrangement.slots) else ()) + (("lead",) if arrangement.looped
                                                            else ())


def _description(arrangement: Arrangement) -> str:
    """The generated module's docstring: the written-out slots, then the obstacle groups (by
    kind: the source does not depend on how many)."""
    lines = [f"{s.label}: {type(s.component).__module__}.{type(s.component).__qualname__}"
             for s in arrangement.slots[:arrangement.fixed]]
    for g, group in enumerate(arrangement.groups):
        kind = type(arrangement.slots[group.first].component)
        lines.append(f"obstacle group {g}: {kind.__module__}.{kind.__qualname__}, a loop over "
                     f"its members (their count and places read at run time)")
    if not arrangement.literal_agents:
        lines.append("agents: their count read at run time")
    return "\n".join(lines)
