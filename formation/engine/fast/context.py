"""The context phase of a generated step loop: the leader, the obstacles, the closest pair.

:func:`context_phase` writes the phase :mod:`formation.engine.fast.generate` splices
into the step loop at ``t``: the leader's state, every obstacle's distance and
direction from every agent (``od`` (O, A), ``odir`` (O, A, D)), its
passed-latch, the leader's distance from the nearest obstacle, the smallest
clearance and the closest agent pair. :func:`radius_lines` writes the
driver's lines filling ``radii`` (O,) once per candidate.

Obstacles are written out one block each, or run in groups
(:mod:`formation.engine.fast.arrange`): one loop body per group over its members'
stacked numbers, each member's place in the scenario read from ``ipar``. A
group writes its members' measurements at their places; the reductions
(clearance, the leader's nearest obstacle) then run over the places in the
scenario's order, as the written-out blocks do, so the numbers are the same.
"""

from __future__ import annotations

from formation.engine.fast.arrange import N_I, Arrangement
from formation.engine.fast.splice import Phase


def _member(arrangement: Arrangement, g: int, indent: str) -> list[str]:
    """The lines opening a loop over group ``g``'s members: ``c`` its column, ``o`` its place,
    ``Dm``/``Tm`` its packed numbers and tunables (contiguous in the stacked arrays)."""
    places = N_I + 2 * len(arrangement.groups) - arrangement.fixed
    return [f"{indent}for m in range(ipar[{N_I + 2 * g + 1}]):",
            f"{indent}    c = ipar[{N_I + 2 * g}] + m",
            f"{indent}    o = ipar[{places} + c]",
            f"{indent}    Dm = data[offs[0, c]:offs[0, c + 1]]",
            f"{indent}    Tm = tune[offs[1, c]:offs[1, c + 1]]"]


def _measure(measure: str, passed: str | None, d: str, tn: str, o: str, dim: int, indent: str,
             leader_to: str) -> list[str]:
    """One obstacle's block (kernels ``measure``, ``passed``; numbers ``d``, tunables ``tn``; place
    ``o``); the leader's distance goes to ``leader_to`` (an assignment target or ``None``:
    ``lod`` reduced at once)."""
    z = "r[i, 2]" if dim == 3 else "0.0"
    zl = "rl[2]" if dim == 3 else "0.0"
    inner = indent + "    "
    out = [f"{indent}for i in range(n_agents):",
           f"{inner}dist, dx, dy, dz = {measure}({d}, {tn}, t, r[i, 0], r[i, 1], {z})",
           f"{inner}od[{o}, i] = dist",
           f"{inner}odir[{o}, i, 0] = dx",
           f"{inner}odir[{o}, i, 1] = dy"]
    if dim == 3:
        out.append(f"{inner}odir[{o}, i, 2] = dz")
    if leader_to is None:
        out.append(f"{inner}clearance = nan_min(clearance, dist - radii[{o}])")
    out.append(f"{indent}dist, dx, dy, dz = {measure}({d}, {tn}, t, rl[0], rl[1], {zl})")
    out.append(f"{indent}lod = nan_min(lod, dist)" if leader_to is None
               else f"{indent}{leader_to} = dist")
    out.append(f"{indent}if not passed[{o}]:")
    if passed is not None:     # the obstacle's own rule (a moving one's)
        vzl = "vl[2]" if dim == 3 else "0.0"
        out.append(f"{inner}passed[{o}] = {passed}({d}, {tn}, t, rl[0], rl[1], {zl}, vl[0], "
                   f"vl[1], {vzl})")
    else:
        out += [f"{inner}dot = 0.0", f"{inner}dot += dx * vl[0]", f"{inner}dot += dy * vl[1]"]
        if dim == 3:
            out.append(f"{inner}dot += dz * vl[2]")
        out.append(f"{inner}passed[{o}] = dot > 0.0")
    if leader_to is None:
        out.append(f"{indent}allp = allp and passed[{o}]")
    return out


def _obstacles(arrangement: Arrangement, local: dict, dim: int) -> list[str]:
    slots = arrangement.slots
    if not arrangement.looped:
        out = []
        obstacles = [k for k, s in enumerate(slots) if s.role == "obstacle"]
        for o, k in enumerate(obstacles):
            out += _measure(local[k, "measure"], local.get((k, "passed")), f"D{k}", f"T{k}",
                            str(o), dim, "    ", None)
        return out
    out = []
    for g in range(len(arrangement.groups)):
        out += _member(arrangement, g, "    ")
        out += _measure(local[f"g{g}", "measure"], local.get((f"g{g}", "passed")), "Dm", "Tm",
                        "o", dim, "        ", "lead[o]")
    # the reductions over the places, in the scenario's order (as the written-out blocks)
    return out + ["    for o in range(od.shape[0]):",
                  "        for i in range(n_agents):",
                  "            clearance = nan_min(clearance, od[o, i] - radii[o])",
                  "        lod = nan_min(lod, lead[o])",
                  "        allp = allp and passed[o]"]


def context_phase(arrangement: Arrangement, local: dict, dim: int) -> list[Phase]:
    """The phase ``_context(t, r, rl, vl, od, odir, radii, passed, pw, sw) -> (lod, allp,
    closest, clearance)``; ``local`` maps (column or ``"g<group>"``, role) to a kernel's name."""
    leader = next(k for k, s in enumerate(arrangement.slots) if s.role == "leader")
    out = ["def _context(t, r, rl, vl, od, odir, radii, passed, pw, sw):",
           "    n_agents = r.shape[0]",
           f"    {local[leader, 'state']}(D{leader}, t, rl, vl)",
           "    lod = np.inf", "    allp = True", "    clearance = np.inf"]
    out += _obstacles(arrangement, local, dim)
    # a big swarm's closest pair through a cell list in the sum workspace's tail (the same
    # least square: a minimum does not depend on the order; formation.kernels.neighbours)
    out += ["    if n_agents >= _CELL_MIN:",
            "        smallest = _closest_squared(r, sw[1], 64, _CELL_MIN)",
            "    else:",
            "        smallest = np.inf      # sqrt is monotonic: the least square gives the least distance",
            "        for i in range(n_agents):",
            "            for j in range(i + 1, n_agents):",
            "                s = 0.0",
            *(line for d in range(dim)
              for line in (f"                x = r[i, {d}] - r[j, {d}]", "                s += x * x")),
            "                smallest = nan_min(smallest, s)",
            "    return lod, allp, math.sqrt(smallest), clearance"]
    return [Phase(out)]


def radius_lines(arrangement: Arrangement, local: dict) -> list[str]:
    """The driver's lines writing every obstacle's radius into ``radii`` (O,), once per
    candidate (``data``, ``tune``, ``offs``, ``ipar`` the driver's)."""
    slots = arrangement.slots
    if not arrangement.looped:
        obstacles = [k for k, s in enumerate(slots) if s.role == "obstacle"]
        return [f"    radii[{o}] = {local[k, 'radius']}(D{k}, T{k})"
                for o, k in enumerate(obstacles)]
    out = []
    for g in range(len(arrangement.groups)):
        out += _member(arrangement, g, "    ")
        out.append(f"        radii[o] = {local[f'g{g}', 'radius']}(Dm, Tm)")
    return out
