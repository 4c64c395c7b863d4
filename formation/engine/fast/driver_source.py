"""The driver side of a generated module: one candidate's run and the batch driver.

:func:`simulate_one` writes ``simulate_one``, which allocates a candidate's
arrays, starts its components, fills the frame
(:mod:`formation.engine.fast.frame`), calls the step loop and writes the
candidate's results; :func:`drivers` writes ``run_batch`` over it and the
module's ``SHAPE``. :mod:`formation.engine.fast.generate` assembles them with the
step loop.
"""

from __future__ import annotations

from formation.engine.fast import frame
from formation.engine.fast.arrange import I_OBSTACLES, I_POW_LOOP, I_STEP_LOOP, Arrangement
from formation.engine.fast.context import radius_lines

#: columns of the integer results (``out_ints``)
O_SETTLED, O_REASON, O_STEPS = 0, 1, 2

#: what the step loop receives of the slots: their numbers, this candidate's tunables,
#: state and scratch, each concatenated over the slots, and the offsets of slot k's part in
#: ``offs[:, k:k + 2]`` (rows: data, tunables, state, scratch). Four flat arrays keep the
#: frame short; the loop cuts each written-out slot's views once per candidate.
ROWS = (("D", "data"), ("T", "tune"), ("S", "state_all"), ("W", "scratch_all"))

#: the filter's record, as the kernels read it
FILTER_RECORD = ("filter_active", "filter_change", "filter_infeasibility", "barrier")


def slices(used) -> list[str]:
    """Slot ``k``'s views of the four arrays, by name (``D{k}``, ``T{k}``, ``S{k}``, ``W{k}``)."""
    return [f"    {name}{k} = {whole}[offs[{row}, {k}]:offs[{row}, {k + 1}]]"
            for k in used for row, (name, whole) in enumerate(ROWS)]


def flt(slots) -> str:
    """The filter's record of a step (4, A) in a phase's parameters, when there is a filter or
    a component reads the record (without a filter it stays as numpy's engine leaves it:
    nothing active or changed, a nan barrier)."""
    return ", flt" if any(s.role == "filter" or set(FILTER_RECORD) & set(s.kernels.reads)
                          for s in slots) else ""


def simulate_one(arrangement: Arrangement, local: dict, shapes: dict, extra: tuple) -> list[str]:
    """The source of ``simulate_one(b, ...)``: candidate ``b`` from its first step to its stop.

    Parameters
    ----------
    arrangement : Arrangement
    local : dict
        (column or ``"g<group>"``, role) -> the kernel's name in the module.
    shapes : dict
        :func:`frame.layout_shapes` of the layout (numbers, or ``n_agents``/``n_obs``).
    extra : tuple of str
        The frame's optional rows (:data:`frame.OPTIONAL`).
    """
    slots, layout = arrangement.slots, arrangement.layout
    fixed = range(arrangement.fixed)
    agents = layout.agents if arrangement.literal_agents else "positions.shape[1]"
    obstacles = f"ipar[{I_OBSTACLES}]" if arrangement.looped else layout.obstacles
    out = ["@compiled(ONE_RUN_INLINE)",
           "def simulate_one(b, positions, velocities, gains, fpar, ipar, offs, data, tunes, "
           "out_values, out_ints):",
           f"    n_agents = {agents}",
           f"    n_obs = {obstacles}",
           "    tune = tunes[b]",
           "    columns = offs.shape[1] - 1",
           "    state_all = _zeros(offs[2, columns])",
           "    scratch_all = _zeros(offs[3, columns])",
           *slices(fixed)]
    for k in fixed:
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
    if "lead" in extra:
        out.append(frame.allocate("lead", shapes))
    if "flt" in extra:     # the filter's record: active, change, infeasibility, barrier (row 3)
        out += [frame.allocate("flt", shapes),
                "    flt[0, 3, 0] = np.nan",
                "    flt[1, 3, 0] = np.nan"]
    out += radius_lines(arrangement, local)
    out += [f"    pw = _power_workspace(ipar[{I_POW_LOOP}], n_agents * max(n_obs, n_agents))",
            "    sw = (_zeros_int(3 * 64).reshape((3, 64)), _zeros(64 + _cell_list_floats(n_agents, dim)))",
            *frame.fill(extra),
            f"    steps = _call_step(ipar[{I_STEP_LOOP}], frame, {frame.owners(extra)})",
            f"    reason = frame[{frame.reason_slot(extra)}]",
            f"    if reason == {frame.UNFINISHED}:   # a kernel raised: no other kernel reads the row",
            f"        out_ints[b, {O_REASON}] = reason",
            "        return"]
    return out + _results(slots, local)


def _results(slots, local) -> list[str]:
    """``simulate_one``'s last lines: the settling time, every metric's value, the partial."""
    settling = next(k for k, s in enumerate(slots) if s.role == "settling")
    metrics = [k for k, s in enumerate(slots) if s.role == "metric"]
    out = [f"    settled = {local[settling, 'done']}(D{settling}, T{settling}, S{settling}) "
           f"and reason < 0",
           f"    out_values[b, 0] = ({local[settling, 'value']}(D{settling}, T{settling}, "
           f"S{settling}) if settled else np.nan)"]
    for m, k in enumerate(metrics):
        out.append(f"    out_values[b, {1 + m}] = {local[k, 'value']}(D{k}, T{k}, S{k})")
    return out + [f"    out_values[b, {1 + len(metrics)}] = {local[settling, 'partial']}"
                  f"(D{settling}, T{settling}, S{settling})",
                  f"    out_ints[b, {O_SETTLED}] = 1 if settled else 0",
                  f"    out_ints[b, {O_STEPS}] = steps",
                  f"    out_ints[b, {O_REASON}] = reason      # last: the row is finished (no "
                  f"kernel raised)", ""]


_DRIVERS = '''
#: (agents, dimension) of the initial states the loop takes (``None``: any agent count)
SHAPE = ({agents}, {dim})


@compiled(DRIVER_CACHED)
def run_batch(counter, positions, velocities, gains, fpar, ipar, offs, data, tunes, out_values,
              out_ints):
    """Take candidates one at a time from ``counter`` until none is left; several threads
    may run this at once on the same arguments (it holds no GIL): a dynamic balance."""
    if {wrong_shape} or velocities.shape != positions.shape:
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


def drivers(arrangement: Arrangement) -> str:
    """The source of ``SHAPE`` and ``run_batch``, the driver over ``simulate_one``."""
    dim = arrangement.layout.dim
    if arrangement.literal_agents:
        agents, wrong = arrangement.layout.agents, "positions.shape[1:] != SHAPE"
    else:
        agents, wrong = None, f"positions.shape[2] != {dim}"
    return _DRIVERS.format(O_REASON=O_REASON, UNFINISHED=frame.UNFINISHED, agents=agents,
                           dim=dim, wrong_shape=wrong)
