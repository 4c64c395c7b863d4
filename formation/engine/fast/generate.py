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
from formation.engine.fast.compose import Slot
from formation.engine.fast.splice import Phase, splice_calls

#: slots of the scalar arrays passed to every generated loop
F_DT, F_CAP = 0, 1
N_F = 2
I_STEPS, I_HAS_CAP, I_POW_LOOP, I_STEP_LOOP = 0, 1, 2, 3
N_I = 4
O_SETTLED, O_REASON, O_STEPS = 0, 1, 2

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


def _imports(slots: list[Slot]) -> tuple[list[str], dict]:
    """Import lines of every kernel, and (slot index, role) -> local name."""
    lines, local = [], {}
    for k, slot in enumerate(slots):
        for role, path in sorted(slot.kernels.paths().items()):
            module, function = path.split(":")
            name = f"k{k}_{role}"
            lines.append(f"from {module} import {function} as {name}")
            local[k, role] = name
    return lines, local


#: what the step loop receives of the slots: their numbers, this candidate's tunables,
#: state and scratch, each concatenated over the slots, and the offsets of slot k's part in
#: ``offs[:, k:k + 2]`` (rows: data, tunables, state, scratch). Four flat arrays keep the
#: frame short; the loop cuts each slot's views once per candidate.
_ROWS = (("D", "data"), ("T", "tune"), ("S", "state_all"), ("W", "scratch_all"))


def _slices(used) -> list[str]:
    """Slot ``k``'s views of the four arrays, by name (``D{k}``, ``T{k}``, ``S{k}``, ``W{k}``)."""
    return [f"    {name}{k} = {whole}[offs[{row}, {k}]:offs[{row}, {k + 1}]]"
            for k in used for row, (name, whole) in enumerate(_ROWS)]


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


def _context(slots, local, dim) -> list[Phase]:
    leader = next(k for k, s in enumerate(slots) if s.role == "leader")
    z = "r[i, 2]" if dim == 3 else "0.0"
    zl = "rl[2]" if dim == 3 else "0.0"
    out = ["def _context(t, r, rl, vl, od, odir, radii, passed, pw, sw):",
           "    n_agents = r.shape[0]",
           f"    {local[leader, 'state']}(D{leader}, t, rl, vl)",
           "    lod = np.inf", "    allp = True", "    clearance = np.inf"]
    obstacles = [k for k, s in enumerate(slots) if s.role == "obstacle"]
    for o, k in enumerate(obstacles):
        measure = local[k, "measure"]
        out += ["    for i in range(n_agents):",
                f"        dist, dx, dy, dz = {measure}(D{k}, T{k}, t, r[i, 0], r[i, 1], {z})",
                f"        od[{o}, i] = dist",
                f"        odir[{o}, i, 0] = dx",
                f"        odir[{o}, i, 1] = dy"]
        if dim == 3:
            out.append(f"        odir[{o}, i, 2] = dz")
        out += [f"        clearance = nan_min(clearance, dist - radii[{o}])",
                f"    dist, dx, dy, dz = {measure}(D{k}, T{k}, t, rl[0], rl[1], {zl})",
                "    lod = nan_min(lod, dist)",
                f"    if not passed[{o}]:"]
        if (k, "passed") in local:     # the obstacle's own rule (a moving one's)
            vzl = "vl[2]" if dim == 3 else "0.0"
            out.append(f"        passed[{o}] = {local[k, 'passed']}(D{k}, T{k}, t, rl[0], rl[1], "
                       f"{zl}, vl[0], vl[1], {vzl})")
        else:
            out += ["        dot = 0.0", "        dot += dx * vl[0]", "        dot += dy * vl[1]"]
            if dim == 3:
                out.append("        dot += dz * vl[2]")
            out.append(f"        passed[{o}] = dot > 0.0")
        out.append(f"    allp = allp and passed[{o}]")
    out += ["    smallest = np.inf      # sqrt is monotonic: the least square gives the least distance",
            "    for i in range(n_agents):",
            "        for j in range(i + 1, n_agents):",
            "            s = 0.0",
            *(line for d in range(dim)
              for line in (f"            x = r[i, {d}] - r[j, {d}]", "            s += x * x")),
            "            smallest = nan_min(smallest, s)",
            "    return lod, allp, math.sqrt(smallest), clearance"]
    return [Phase(out)]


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
    for n, k in enumerate(terms):
        reads = _reads(slots[k], k, slots[k].kernels.reads, names)
        call = f"{local[k, 'accelerate']}(i, G[{n}, mode], D{k}, T{k}{reads})"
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


_FILTER_RECORD = ("filter_active", "filter_change", "filter_infeasibility", "barrier")


def _flt(slots) -> str:
    """The filter's record of a step (4, A) in a phase's parameters, when there is a filter or
    a component reads the record (without a filter it stays as numpy's engine leaves it:
    nothing active or changed, a nan barrier)."""
    return ", flt" if any(s.role == "filter" or set(_FILTER_RECORD) & set(s.kernels.reads)
                          for s in slots) else ""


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


def _simulate_one(slots, local, layout, shapes) -> list[str]:
    n = len(slots)
    out = ["@compiled(ONE_RUN_INLINE)",
           "def simulate_one(b, positions, velocities, gains, fpar, ipar, offs, data, tunes, "
           "out_values, out_ints):",
           f"    n_agents = {layout.agents}",
           f"    n_obs = {layout.obstacles}",
           "    tune = tunes[b]",
           f"    state_all = _zeros(offs[2, {n}])",
           f"    scratch_all = _zeros(offs[3, {n}])",
           *_slices(range(n))]
    for k, slot in enumerate(slots):
        if (k, "start") in local:
            out.append(f"    {local[k, 'start']}(D{k}, T{k}, S{k})")
    # the arrays the step loop views by their layout shapes, allocated in those shapes
    out += [f"    dim = {layout.dim}",
            frame.allocate("state", shapes),
            "    for i in range(n_agents):",
            "        for d in range(dim):",
            "            state[0, i, d] = positions[b, i, d]",
            "            state[1, i, d] = velocities[b, i, d]",
            *(frame.allocate(name, shapes) for name in ("sat", "leader", "od", "odir", "passed",
                                                        "radii"))]
    if _flt(slots):     # the filter's record: active, change, infeasibility, barrier (row 3)
        out += [frame.allocate("flt", shapes),
                "    flt[0, 3, 0] = np.nan",
                "    flt[1, 3, 0] = np.nan"]
    obstacles = [k for k, s in enumerate(slots) if s.role == "obstacle"]
    for o, k in enumerate(obstacles):
        out.append(f"    radii[{o}] = {local[k, 'radius']}(D{k}, T{k})")
    has = bool(_flt(slots))
    out += [f"    pw = _power_workspace(ipar[{I_POW_LOOP}], n_agents * max(n_obs, n_agents))",
            "    sw = (_zeros_int(3 * 64).reshape((3, 64)), _zeros(64))",
            *frame.fill(has),
            f"    steps = _call_step(ipar[{I_STEP_LOOP}], frame, {frame.owners(has)})",
            f"    reason = frame[{frame.reason_slot(has)}]",
            f"    if reason == {frame.UNFINISHED}:   # a kernel raised: no other kernel reads the row",
            f"        out_ints[b, {O_REASON}] = reason",
            "        return"]
    settling = next(k for k, s in enumerate(slots) if s.role == "settling")
    metrics = [k for k, s in enumerate(slots) if s.role == "metric"]
    out += [f"    settled = {local[settling, 'done']}(D{settling}, T{settling}, S{settling}) "
            f"and reason < 0",
            f"    out_values[b, 0] = ({local[settling, 'value']}(D{settling}, T{settling}, "
            f"S{settling}) if settled else np.nan)"]
    for m, k in enumerate(metrics):
        out.append(f"    out_values[b, {1 + m}] = {local[k, 'value']}(D{k}, T{k}, S{k})")
    out += [f"    out_values[b, {1 + len(metrics)}] = {local[settling, 'partial']}(D{settling}, "
            f"T{settling}, S{settling})",
            f"    out_ints[b, {O_SETTLED}] = 1 if settled else 0",
            f"    out_ints[b, {O_STEPS}] = steps",
            f"    out_ints[b, {O_REASON}] = reason      # last: the row is finished (no kernel "
            f"raised)", ""]
    return out


_DRIVERS = '''
#: (agents, dimension) of the arrays the step loop views by literal shapes
SHAPE = ({agents}, {dim})


@compiled(DRIVER_CACHED)
def run_batch(counter, positions, velocities, gains, fpar, ipar, offs, data, tunes, out_values,
              out_ints):
    """Take candidates one at a time from ``counter`` until none is left; several threads
    may run this at once on the same arguments (it holds no GIL): a dynamic balance."""
    if positions.shape[1:] != SHAPE or velocities.shape != positions.shape:
        raise ValueError("initial states of another shape than the loop's (SHAPE)")
    batch = positions.shape[0]
    while True:
        b = fetch_add(counter, 0, 1)
        if b >= batch:
            break
        simulate_one(b, positions, velocities, gains, fpar, ipar, offs, data, tunes, out_values,
                     out_ints)
        if out_ints[b, {O_REASON}] == {UNFINISHED}:      # a kernel raised: start no other row
            fetch_add(counter, 0, batch)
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
    """The generated module's source for ``slots`` in step ``order`` for ``layout``'s agent
    count and dimension (its arrays' shapes are literals: :func:`frame.layout_shapes`)."""
    dim = layout.dim
    shapes = frame.layout_shapes(layout.agents, dim, layout.obstacles)
    imports, local = _imports(slots)
    description = "\n".join(f"{s.label}: {type(s.component).__module__}."
                            f"{type(s.component).__qualname__}" for s in slots)
    parts = [_HEADER.format(description=description), *imports, "", ""]
    # each builder writes its phases as functions, whose bodies are spliced into the step
    # loop where it calls them (formation.engine.fast.splice)
    phases = (_context(slots, local, dim) + _control(slots, local, dim)
              + _propagate(slots, local) + _observe(slots, local))
    body = _RUN_PAPER if order == "paper" else _RUN_STANDARD
    has = bool(_flt(slots))
    calls = dict(flt0=", flt[0]" if has else "",
                 flt1=", flt[1]" if has else "",
                 advance_flt="\n        _advance_rows(flt)" if has else "")
    run = (_RUN_HEAD + body).format(order=order, F_DT=F_DT, I_STEPS=I_STEPS,
                                    REASON=frame.reason_slot(has),
                                    frame="\n".join(frame.read(has, shapes)),
                                    views="\n".join(_slices(range(len(slots)))), **calls)
    parts.append(splice_calls(run, {p.name: p for p in phases}))
    parts += [""] + _simulate_one(slots, local, layout, shapes)
    parts.append(_DRIVERS.format(O_REASON=O_REASON, UNFINISHED=frame.UNFINISHED,
                                 agents=layout.agents, dim=dim))
    parts.append(_STEP_ADDRESS)
    return _drop_unused_views("\n".join(parts))
