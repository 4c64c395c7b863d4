"""Compiled fast path of the engine: one numba loop per candidate.

:func:`formation.engine.run` dispatches here on its own when nothing is
recorded and :func:`supports` says every component of the model has a
kernel; ``run(..., engine="numpy")`` or the environment variable
``FORMATION_ENGINE=numpy`` keeps the numpy path. Results are the numpy
path's, bit for bit (see *Arithmetic*).

Design
------
* Every kernel is defined once, at module level, with ``@njit(cache=True)``:
  compiled code goes to numba's disk cache and later processes load it in
  well under a second instead of recompiling (the first compile takes about
  20 s).
* Components are *described*, not compiled: an adapter per built-in class
  (the ``*_ADAPTERS`` tables, keyed on the exact class) packs its kind and
  static parameters into small float64/int64 arrays, and the kernels branch
  on those runtime codes. A subclass or a third party's plug-in has no
  adapter, so :func:`supports` is False and the numpy path runs it.
* Every argument is a C-contiguous float64 or int64 array of fixed ndim, so
  each kernel has exactly one compiled signature.
* Candidates are simulated independently, each from its first step to its
  own stop (no compaction needed). The parallel driver hands candidates to
  ``threads`` workers through an atomic counter (load balancing for runs of
  very different lengths); which thread runs a candidate never changes its
  numbers, so results are bit-identical for any thread count.

Arithmetic
----------
The kernels follow ``formation/engine.py`` and the plug-ins operation by
operation: the same association, sums over ``j`` in ascending order with
``j == i`` included (the ``inf`` diagonal), numpy's pairwise summation where
numpy reduces a contiguous block (:func:`_pairwise_sum`), ``nan``-propagating
minima and maxima, and numpy's division semantics (``error_model="numpy"``:
``x / 0`` is ``inf`` or ``nan``, never an exception). ``array ** p`` in
numpy runs numpy's own power loop (on AVX-512 machines a SIMD pow that
differs from the C library's in the last bit for a few percent of
arguments, enough to change a long chaotic run), so the obstacle term calls
that very loop (:func:`power_loop`) and falls back to the C library's pow
only if the loop cannot be found and verified.

Speed
-----
About 0.5 us per candidate-step on one core for the paper's four agents.
Two things matter for that: the helpers called every step are compiled
with ``_nrt=False`` (numba otherwise updates the reference count of every
array argument on entry and exit, an atomic operation each), and the
per-agent sums are kept in local variables, not written to and read back
from small arrays.
"""

from __future__ import annotations

import math
import threading

import numpy as np

from .engine import ORDERS, CandidateParams, Model, Outcome
from .plugins import checks as _checks
from .plugins import dynamics as _dynamics
from .plugins import formation_terms as _formation_terms
from .plugins import leaders as _leaders
from .plugins import limits as _limits
from .plugins import metrics as _metrics
from .plugins import obstacles as _obstacles
from .plugins import schedules as _schedules
from .plugins import terms as _terms

try:  # numba is optional: without it every model runs on the numpy path
    import numba
    from numba import njit, prange
    from numba.core import cgutils, types
    from numba.extending import intrinsic
except ImportError:  # pragma: no cover - exercised only without numba
    numba = None
    prange = range

    def njit(*args, **kwargs):
        if len(args) == 1 and callable(args[0]) and not kwargs:
            return args[0]
        return lambda f: f

    def intrinsic(f):
        return f

__all__ = ["supports", "unsupported", "run", "warmup", "available"]


def _no_refcount_option() -> dict:
    """``_nrt=False`` where numba knows it: helpers called every step, which never allocate,
    then skip the reference counting of their array arguments (an atomic update per array
    on entry and exit, the largest cost of a step otherwise)."""
    try:
        from numba.core.cpu import CPUTargetOptions
    except ImportError:
        return {}
    return {"_nrt": False} if hasattr(CPUTargetOptions, "_nrt") else {}


_NO_REFCOUNT = _no_refcount_option()

# -- codes shared by the adapters and the kernels ------------------------------

TERM_INVERSE_DISTANCE, TERM_UNIT_VECTOR, TERM_VELOCITY_CONSENSUS = 0, 1, 2
TERM_RING_SPRING, TERM_VELOCITY_MATCH, TERM_OBSTACLE, TERM_OFFSET_SPRING = 3, 4, 5, 6
SCHED_CONSTANT, SCHED_LATCHED, SCHED_HYSTERESIS = 0, 1, 2
LEADER_CONSTANT, LEADER_WAYPOINTS = 0, 1
DYN_ZOH, DYN_ZOH_DRAG, DYN_RK4 = 0, 1, 2
CHECK_SEPARATION, CHECK_CLEARANCE, CHECK_FINITE = 0, 1, 2
SETTLE_PAPER, SETTLE_HOLD = 0, 1
METRIC_MIN_AGENT, METRIC_MIN_OBSTACLE, METRIC_SATURATED, METRIC_PEAK_SPEED, METRIC_EFFORT = range(5)
ORDER_PAPER, ORDER_STANDARD = 0, 1

# fpar slots
F_DT, F_DT2_HALF, F_DRAG, F_DECAY, F_PHI1, F_PHI2, F_HALF_DT, F_SIXTH_DT = range(8)
F_MAX_ACC, F_MAX_SPEED, F_LEADER_SPEED, F_HYSTERESIS, F_TOLERANCE, F_HOLD_SLACK = range(8, 14)
F_CAP = 14
N_F = 15
# ipar slots
I_STEPS, I_ORDER, I_DYN, I_HAS_ACC, I_HAS_SPEED, I_LEADER, I_LEADER_STOP = range(7)
I_SCHED, I_SETTLE, I_TRIGGER_SWITCH, I_HAS_CAP, I_POW_LOOP = range(7, 12)
N_I = 12
# columns of the integer output
O_SETTLED, O_REASON, O_STEPS = 0, 1, 2


class _NoKernel(Exception):
    """A built-in component with an option the kernels do not implement."""


# -- adapters: built-in class -> packed description ---------------------------

def _term_inverse(term):
    return TERM_INVERSE_DISTANCE, (0.0, 0.0), None, None


def _term_unit(term):
    return TERM_UNIT_VECTOR, (0.0, 0.0), None, None


def _term_consensus(term):
    return TERM_VELOCITY_CONSENSUS, (0.0, 0.0), None, None


def _term_ring(term):
    return TERM_RING_SPRING, (float(term.ring_radius), 0.0), None, None


def _term_match(term):
    return TERM_VELOCITY_MATCH, (0.0, 0.0), None, None


def _term_obstacle(term):
    if term.measure not in ("center", "surface"):
        raise _NoKernel(f"measure={term.measure!r}")
    return (TERM_OBSTACLE, (float(term.power), 1.0 if term.measure == "surface" else 0.0), "reach",
            None)


def _term_offset_spring(term):
    if term.frame not in ("world", "heading"):
        raise _NoKernel(f"frame={term.frame!r}")
    return (TERM_OFFSET_SPRING, (1.0 if term.frame == "heading" else 0.0, 0.0), None,
            np.asarray(term._offsets, dtype=np.float64))


#: term class -> (kind, (two static floats), name of its per-candidate tunable or None,
#: per-agent vectors (A, D) or None)
TERM_ADAPTERS = {
    _terms.InverseDistanceRepulsion: _term_inverse,
    _terms.UnitVectorRepulsion: _term_unit,
    _terms.VelocityConsensus: _term_consensus,
    _terms.LeaderRingSpring: _term_ring,
    _terms.LeaderVelocityMatch: _term_match,
    _terms.ObstaclePowerRepulsion: _term_obstacle,
    _formation_terms.LeaderOffsetSpring: _term_offset_spring,
}


def _dyn_double_integrator(dyn, dt):
    drag = float(dyn.drag)
    f = {F_DRAG: drag, F_HALF_DT: 0.5 * dt, F_SIXTH_DT: dt / 6.0, F_DT2_HALF: dt * dt / 2.0}
    if dyn.integrator == "rk4":
        return DYN_RK4, f
    if dyn.integrator != "zoh":
        raise _NoKernel(f"integrator={dyn.integrator!r}")
    if drag == 0.0:
        return DYN_ZOH, f
    decay = math.exp(-drag * dt)                 # as DoubleIntegrator.step
    phi1 = (1.0 - decay) / drag
    phi2 = (dt - phi1) / drag
    f.update({F_DECAY: decay, F_PHI1: phi1, F_PHI2: phi2})
    return DYN_ZOH_DRAG, f


DYNAMICS_ADAPTERS = {_dynamics.DoubleIntegrator: _dyn_double_integrator}


def _sched_constant(s):
    return SCHED_CONSTANT, 0.0, None


def _sched_latched(s):
    return SCHED_LATCHED, 0.0, "switch_distance"


def _sched_hysteresis(s):
    return SCHED_HYSTERESIS, float(s.hysteresis), "switch_distance"


#: schedule class -> (kind, hysteresis, name of its per-candidate tunable or None)
SCHEDULE_ADAPTERS = {
    _schedules.ConstantSchedule: _sched_constant,
    _schedules.LatchedDistanceSwitch: _sched_latched,
    _schedules.HysteresisDistanceSwitch: _sched_hysteresis,
}


def _leader_constant(leader):
    points = np.array([leader.start, leader.velocity], dtype=np.float64)
    dim = points.shape[1]
    return LEADER_CONSTANT, points, np.zeros((1, dim)), np.zeros(2), 0.0, 0


def _leader_waypoints(leader):
    if leader.after_end not in ("continue", "stop"):
        raise _NoKernel(f"after_end={leader.after_end!r}")
    return (LEADER_WAYPOINTS, np.asarray(leader._points, dtype=np.float64),
            np.asarray(leader._units, dtype=np.float64),
            np.asarray(leader._arrive, dtype=np.float64),
            float(leader.speed), int(leader.after_end == "stop"))


#: leader class -> (kind, points, units, arrival times, speed, stop-at-end)
LEADER_ADAPTERS = {
    _leaders.ConstantVelocityLeader: _leader_constant,
    _leaders.WaypointLeader: _leader_waypoints,
}


def _obstacle_circle(obstacle):
    return np.asarray(obstacle._center, dtype=np.float64)[:2], float(obstacle.radius)


OBSTACLE_ADAPTERS = {_obstacles.Circle: _obstacle_circle}


def _limits_norm_clip(limits):
    acc, speed = limits.max_acceleration, limits.max_speed
    return (acc is not None, 0.0 if acc is None else float(acc),
            speed is not None, 0.0 if speed is None else float(speed))


LIMITS_ADAPTERS = {_limits.NormClip: _limits_norm_clip}

CHECK_ADAPTERS = {
    _checks.AgentSeparation: lambda c: (CHECK_SEPARATION, float(c.min_distance)),
    _checks.ObstacleClearance: lambda c: (CHECK_CLEARANCE, float(c.min_clearance)),
    _checks.FiniteState: lambda c: (CHECK_FINITE, 0.0),
}


def _settle_paper(m):
    return SETTLE_PAPER, float(m.tolerance), 0.0, 0


def _settle_hold(m):
    if m.trigger not in ("gain-switch", "obstacle-passed"):
        raise _NoKernel(f"trigger={m.trigger!r}")
    return SETTLE_HOLD, float(m.tolerance), float(m.hold) - 1e-9, int(m.trigger == "gain-switch")


#: settling class -> (kind, tolerance, hold - 1e-9, trigger is gain-switch)
SETTLING_ADAPTERS = {_metrics.PaperSettling: _settle_paper, _metrics.HoldBandSettling: _settle_hold}

METRIC_ADAPTERS = {
    _metrics.MinAgentDistance: lambda m: METRIC_MIN_AGENT,
    _metrics.MinObstacleClearance: lambda m: METRIC_MIN_OBSTACLE,
    _metrics.SaturatedSteps: lambda m: METRIC_SATURATED,
    _metrics.PeakSpeed: lambda m: METRIC_PEAK_SPEED,
    _metrics.ControlEffort: lambda m: METRIC_EFFORT,
}


def _components(model: Model):
    """(label, component, adapter table) for every component of ``model``."""
    yield "dynamics", model.dynamics, DYNAMICS_ADAPTERS
    for term_id, term in model.terms.items():
        yield f"terms.{term_id}", term, TERM_ADAPTERS
    yield "schedule", model.schedule, SCHEDULE_ADAPTERS
    yield "leader", model.leader, LEADER_ADAPTERS
    for i, obstacle in enumerate(model.obstacles):
        yield f"obstacles[{i}]", obstacle, OBSTACLE_ADAPTERS
    yield "limits", model.limits, LIMITS_ADAPTERS
    for i, check in enumerate(model.checks):
        yield f"checks[{i}]", check, CHECK_ADAPTERS
    yield "settling", model.settling, SETTLING_ADAPTERS
    for metric in model.metrics:
        yield f"metrics.{metric.result_name}", metric, METRIC_ADAPTERS


def available() -> bool:
    """Whether numba is installed (the fast path exists at all)."""
    return numba is not None


def unsupported(model: Model) -> list[str]:
    """Why ``model`` cannot run on the fast path: one line per component without a kernel.

    Empty when :func:`supports` is True.
    """
    if numba is None:
        return ["numba is not installed (pip install numba)"]
    problems = []
    if model.order not in ORDERS:
        problems.append(f"order {model.order!r}")
    for label, component, table in _components(model):
        adapter = table.get(type(component))
        if adapter is None:
            problems.append(f"{label}: {type(component).__module__}.{type(component).__qualname__} "
                            f"has no fast-path kernel")
            continue
        try:
            if table is DYNAMICS_ADAPTERS:
                adapter(component, float(model.dt))
            else:
                adapter(component)
        except _NoKernel as exc:
            problems.append(f"{label}: {type(component).__qualname__} option {exc} has no "
                            f"fast-path kernel")
    return problems


def supports(model: Model) -> bool:
    """True when every component of ``model`` is a built-in class with a kernel."""
    return not unsupported(model)


# -- packing -------------------------------------------------------------------

def _initial(values, batch: int) -> np.ndarray:
    values = np.asarray(values, dtype=np.float64)
    if values.ndim == 2:
        values = np.repeat(values[None], batch, axis=0)
    return np.ascontiguousarray(values, dtype=np.float64)


def _candidate_values(params: CandidateParams, key: str, name: str, default, batch: int):
    table = params.for_component(key)
    if name in table:
        return np.asarray(table[name], dtype=np.float64)
    return np.full(batch, float(default))


def _pack(model: Model, params: CandidateParams):
    batch = params.batch
    dt = float(model.dt)
    fpar = np.zeros(N_F)
    ipar = np.zeros(N_I, dtype=np.int64)
    fpar[F_DT] = dt
    ipar[I_STEPS] = int(model.steps)
    ipar[I_ORDER] = ORDER_PAPER if model.order == "paper" else ORDER_STANDARD

    kind, coefficients = DYNAMICS_ADAPTERS[type(model.dynamics)](model.dynamics, dt)
    ipar[I_DYN] = kind
    for slot, value in coefficients.items():
        fpar[slot] = value

    n_terms = len(model.terms)
    n_modes = len(model.schedule.modes)
    term_kind = np.zeros(n_terms, dtype=np.int64)
    term_par = np.zeros((n_terms, 2))
    positions = _initial(model.initial_positions, batch)
    velocities = _initial(model.initial_velocities, batch)
    if positions.shape[0] != batch or velocities.shape[0] != batch:
        raise ValueError(f"initial state holds {positions.shape[0]} candidates, the parameters "
                         f"{batch}")
    agents, dim = positions.shape[1:]
    term_vec = np.zeros((n_terms, agents, dim))
    gains = np.zeros((batch, n_terms, n_modes))
    tune = np.zeros((batch, n_terms))
    for k, (term_id, term) in enumerate(model.terms.items()):
        code, static, tunable, vectors = TERM_ADAPTERS[type(term)](term)
        term_kind[k] = code
        term_par[k] = static
        if vectors is not None:
            if vectors.shape != (agents, dim):   # as LeaderOffsetSpring.acceleration
                raise ValueError(f"offsets: expected {agents} offsets of {dim} components "
                                 f"(agents.count x agents.dim), got {vectors.shape[0]} of "
                                 f"{vectors.shape[1]}")
            term_vec[k] = vectors
        table = params.gains.get(term_id, {})
        if "gain" not in table:
            raise KeyError(f"no gain of term {term_id!r} in the candidate parameters")
        gains[:, k, :] = np.asarray(table["gain"], dtype=np.float64).reshape(batch, -1)[:, :n_modes]
        if tunable is not None:
            tune[:, k] = _candidate_values(params, f"terms.{term_id}", tunable,
                                           getattr(term, tunable), batch)

    code, hysteresis, tunable = SCHEDULE_ADAPTERS[type(model.schedule)](model.schedule)
    ipar[I_SCHED] = code
    fpar[F_HYSTERESIS] = hysteresis
    if tunable is None:
        switch = np.zeros(batch)
    else:
        switch = _candidate_values(params, "schedule", tunable, getattr(model.schedule, tunable),
                                   batch)

    code, points, units, arrive, speed, stop = LEADER_ADAPTERS[type(model.leader)](model.leader)
    ipar[I_LEADER] = code
    ipar[I_LEADER_STOP] = stop
    fpar[F_LEADER_SPEED] = speed

    described = [OBSTACLE_ADAPTERS[type(o)](o) for o in model.obstacles]
    centers = np.array([c for c, _ in described], dtype=np.float64).reshape(len(described), 2)
    radii = np.array([r for _, r in described], dtype=np.float64)

    has_acc, max_acc, has_speed, max_speed = LIMITS_ADAPTERS[type(model.limits)](model.limits)
    ipar[I_HAS_ACC], ipar[I_HAS_SPEED] = int(has_acc), int(has_speed)
    fpar[F_MAX_ACC], fpar[F_MAX_SPEED] = max_acc, max_speed

    described = [CHECK_ADAPTERS[type(c)](c) for c in model.checks]
    check_kind = np.array([k for k, _ in described], dtype=np.int64)
    check_par = np.array([p for _, p in described], dtype=np.float64)

    settling = SETTLING_ADAPTERS[type(model.settling)]
    code, tolerance, hold_slack, trigger_switch = settling(model.settling)
    ipar[I_SETTLE], ipar[I_TRIGGER_SWITCH] = code, trigger_switch
    fpar[F_TOLERANCE], fpar[F_HOLD_SLACK] = tolerance, hold_slack
    metric_kind = np.array([METRIC_ADAPTERS[type(m)](m) for m in model.metrics], dtype=np.int64)
    ipar[I_POW_LOOP] = power_loop()
    cap = getattr(model, "settling_cap", None)
    ipar[I_HAS_CAP] = int(cap is not None)
    fpar[F_CAP] = 0.0 if cap is None else float(cap)
    return (_f(positions), _f(velocities), _f(gains), _f(tune), _f(switch), _i(term_kind),
            _f(term_par), _f(term_vec), _f(points), _f(units), _f(arrive), _f(centers), _f(radii),
            _i(check_kind), _f(check_par), _i(metric_kind), _f(fpar), _i(ipar))


def _f(values) -> np.ndarray:
    """A fresh, writable, C-ordered float64 copy (one kernel signature for every call)."""
    return np.array(values, dtype=np.float64, order="C")


def _i(values) -> np.ndarray:
    return np.array(values, dtype=np.int64, order="C")


# -- kernels -------------------------------------------------------------------

@intrinsic
def _fetch_add(typingctx, array, index, value):
    """Atomically ``old = array[index]; array[index] += value; return old`` (int64)."""
    sig = types.int64(array, types.intp, types.int64)

    def codegen(context, builder, signature, args):
        array_type = signature.args[0]
        view = context.make_array(array_type)(context, builder, args[0])
        pointer = cgutils.get_item_pointer(context, builder, array_type, view, [args[1]])
        return builder.atomic_rmw("add", pointer, args[2], "seq_cst")

    return sig, codegen


@intrinsic
def _call_ufunc_loop(typingctx, address, call):
    """Call the numpy inner loop at ``address`` with ``call`` = (args[3], dimensions[1], steps[3]).

    A numpy ufunc loop is ``void (char **args, npy_intp const *dimensions,
    npy_intp const *steps, void *data)``; the address is a runtime value, so
    the compiled code stays cacheable.
    """
    sig = types.void(types.int64, call)

    def codegen(context, builder, signature, args):
        from llvmlite import ir

        byte_ptr = ir.IntType(8).as_pointer()
        intp = context.get_value_type(types.intp)
        fnty = ir.FunctionType(ir.VoidType(), [byte_ptr.as_pointer(), intp.as_pointer(),
                                               intp.as_pointer(), byte_ptr])
        function = builder.inttoptr(args[0], fnty.as_pointer())
        view = context.make_array(signature.args[1])(context, builder, args[1])
        base = builder.bitcast(view.data, intp.as_pointer())
        loop_args = builder.bitcast(base, byte_ptr.as_pointer())
        dimensions = builder.gep(base, [ir.Constant(ir.IntType(32), 3)])
        steps = builder.gep(base, [ir.Constant(ir.IntType(32), 4)])
        builder.call(function, [loop_args, dimensions, steps, ir.Constant(byte_ptr, None)])
        return context.get_dummy_value()

    return sig, codegen


@njit(cache=True, error_model="numpy", **_NO_REFCOUNT)
def _nan_min(a, b):
    """``np.minimum``: nan if either is nan."""
    if a != a or b != b:
        return np.nan
    return a if a <= b else b


@njit(cache=True, error_model="numpy", **_NO_REFCOUNT)
def _nan_max(a, b):
    """``np.maximum``: nan if either is nan."""
    if a != a or b != b:
        return np.nan
    return a if a >= b else b


@njit(cache=True, error_model="numpy", **_NO_REFCOUNT)
def _block_sum(a, start, n):
    """numpy's pairwise_sum for a block of ``n <= 128`` values (8 accumulators)."""
    if n < 8:
        res = 0.0
        for i in range(start, start + n):
            res += a[i]
        return res
    r0, r1, r2, r3 = a[start], a[start + 1], a[start + 2], a[start + 3]
    r4, r5, r6, r7 = a[start + 4], a[start + 5], a[start + 6], a[start + 7]
    i = 8
    end = n - n % 8
    while i < end:
        p = start + i
        r0 += a[p]
        r1 += a[p + 1]
        r2 += a[p + 2]
        r3 += a[p + 3]
        r4 += a[p + 4]
        r5 += a[p + 5]
        r6 += a[p + 6]
        r7 += a[p + 7]
        i += 8
    res = ((r0 + r1) + (r2 + r3)) + ((r4 + r5) + (r6 + r7))
    while i < n:
        res += a[start + i]
        i += 1
    return res


@njit(cache=True, error_model="numpy", **_NO_REFCOUNT)
def _pairwise_sum(a, start, n, stack, left):
    """numpy's pairwise summation of ``a[start:start + n]`` (``np.add.reduce`` of a contiguous run).

    Above 128 values numpy splits the run in two halves (the first a multiple
    of 8 long) and adds the halves' sums; done here with an explicit stack
    (``stack`` int64 (3, 64), ``left`` float64 (64,), the caller's scratch),
    since numba's disk cache does not handle recursive functions.
    """
    if n <= 128:
        return _block_sum(a, start, n)
    right_start = stack[0]
    right_n = stack[1]
    stage = stack[2]                           # 0: computing the left half, 1: the right half
    top = 0
    cur_start, cur_n = start, n
    while True:
        while cur_n > 128:                     # descend into left halves
            half = cur_n // 2
            half -= half % 8
            right_start[top] = cur_start + half
            right_n[top] = cur_n - half
            stage[top] = 0
            top += 1
            cur_n = half
        value = _block_sum(a, cur_start, cur_n)
        while top > 0 and stage[top - 1] == 1:  # both halves known: combine and go up
            top -= 1
            value = left[top] + value
        if top == 0:
            return value
        left[top - 1] = value                  # a left half is done: do its right half
        stage[top - 1] = 1
        cur_start, cur_n = right_start[top - 1], right_n[top - 1]


@njit(cache=True, error_model="numpy", **_NO_REFCOUNT)
def _leader_state(t, ipar, fpar, points, units, arrive, rl, vl):
    dim = rl.shape[0]
    if ipar[I_LEADER] == LEADER_CONSTANT:
        for d in range(dim):
            rl[d] = points[0, d] + points[1, d] * t
            vl[d] = points[1, d]
        return
    n_points = arrive.shape[0]
    count = 0                                 # np.searchsorted(arrive, t, side="right")
    while count < n_points and arrive[count] <= t:
        count += 1
    leg = min(count - 1, units.shape[0] - 1)
    leg = max(leg, 0)
    if t >= arrive[n_points - 1] and ipar[I_LEADER_STOP] == 1:
        for d in range(dim):
            rl[d] = points[n_points - 1, d]
            vl[d] = 0.0
    else:
        speed = fpar[F_LEADER_SPEED]
        elapsed = t - arrive[leg]
        for d in range(dim):
            vl[d] = units[leg, d] * speed
            rl[d] = points[leg, d] + vl[d] * elapsed


@njit(cache=True, error_model="numpy", **_NO_REFCOUNT)
def _context(t, r, rl, vl, ipar, fpar, points, units, arrive, centers, radii, od, odir, passed):
    """The leader and obstacle part of a StepContext; returns its scalars.

    Fills ``rl``, ``vl``, ``od`` (O, A), ``odir`` (O, A, D) and updates the
    per-obstacle ``passed`` latch. Returns (leader-obstacle distance, leader
    passed every obstacle, closest agent pair distance, smallest clearance).
    """
    n_agents, dim = r.shape
    n_obs = centers.shape[0]
    _leader_state(t, ipar, fpar, points, units, arrive, rl, vl)
    leader_distance = np.inf
    all_passed = True
    clearance = np.inf
    for o in range(n_obs):
        cx, cy = centers[o, 0], centers[o, 1]
        for i in range(n_agents):
            ox = r[i, 0] - cx
            oy = r[i, 1] - cy
            s = 0.0
            s += ox * ox
            s += oy * oy
            dist = math.sqrt(s)
            od[o, i] = dist
            if dist > 0.0:
                odir[o, i, 0] = ox / dist
                odir[o, i, 1] = oy / dist
            else:
                odir[o, i, 0] = 0.0
                odir[o, i, 1] = 0.0
            for d in range(2, dim):
                odir[o, i, d] = 0.0
            clearance = _nan_min(clearance, dist - radii[o])
        ox = rl[0] - cx
        oy = rl[1] - cy
        s = 0.0
        s += ox * ox
        s += oy * oy
        dist = math.sqrt(s)
        leader_distance = _nan_min(leader_distance, dist)
        if not passed[o]:
            if dist > 0.0:
                dx = ox / dist
                dy = oy / dist
            else:
                dx = 0.0
                dy = 0.0
            dot = 0.0
            dot += dx * vl[0]
            dot += dy * vl[1]
            for d in range(2, dim):
                dot += 0.0 * vl[d]
            passed[o] = dot > 0.0
        all_passed = all_passed and passed[o]
    closest = np.inf
    for i in range(n_agents):
        for j in range(i + 1, n_agents):
            s = 0.0
            for d in range(dim):
                x = r[i, d] - r[j, d]
                s += x * x
            closest = _nan_min(closest, math.sqrt(s))
    return leader_distance, all_passed, closest, clearance


@njit(cache=True, error_model="numpy", **_NO_REFCOUNT)
def _control(b, mode, r, v, rl, vl, od, odir, radii, term_kind, term_par, term_vec, gains, tune,
             ipar, fpar, acc, sat, strength, pow_work, pow_call):
    """Sum the terms with the gains of ``mode`` and limit: fills ``acc`` (A, D) and ``sat`` (A,).

    Per agent, the components are accumulated in local variables (x, y and,
    in 3-D, z) in the numpy path's order of operations.
    """
    n_agents, dim = r.shape
    three = dim == 3
    n_obs = od.shape[0]
    n_terms = term_kind.shape[0]
    loop = ipar[I_POW_LOOP]
    for k in range(n_terms):
        # obstacle strengths (reach / d) ** power of every agent and obstacle, in one call of
        # numpy's power loop (bit-identical to ``array ** power``) or by the C library's pow
        if term_kind[k] != TERM_OBSTACLE or n_obs == 0:
            continue
        reach = tune[b, k]
        power = term_par[k, 0]
        surface = term_par[k, 1] != 0.0
        n = n_agents * n_obs
        for i in range(n_agents):
            for o in range(n_obs):
                dist = od[o, i] - radii[o] if surface else od[o, i]
                if loop != 0:
                    pow_work[i * n_obs + o] = reach / dist
                else:
                    strength[k, i, o] = (reach / dist) ** power
        if loop != 0:
            pow_work[n] = power
            pow_call[1] = pow_call[0] + 8 * n
            pow_call[2] = pow_call[1] + 8
            pow_call[3] = n
            _call_ufunc_loop(loop, pow_call)
            for i in range(n_agents):
                for o in range(n_obs):
                    strength[k, i, o] = pow_work[n + 1 + i * n_obs + o]
    limited = ipar[I_HAS_ACC] == 1
    limit = fpar[F_MAX_ACC]
    for i in range(n_agents):
        rx, ry = r[i, 0], r[i, 1]
        rz = r[i, 2] if three else 0.0
        ax = ay = az = 0.0
        for k in range(n_terms):
            kind = term_kind[k]
            g = gains[b, k, mode]
            px = py = pz = 0.0
            if kind == TERM_INVERSE_DISTANCE or kind == TERM_UNIT_VECTOR:
                for j in range(n_agents):       # j == i adds (r_i - r_i) / inf, as numpy does
                    dx = rx - r[j, 0]
                    dy = ry - r[j, 1]
                    dz = rz - r[j, 2] if three else 0.0
                    if j == i:
                        d2 = np.inf
                    else:
                        d2 = 0.0
                        d2 += dx * dx
                        d2 += dy * dy
                        if three:
                            d2 += dz * dz
                    if kind == TERM_UNIT_VECTOR:
                        d2 = math.sqrt(d2)
                    px += dx / d2
                    py += dy / d2
                    if three:
                        pz += dz / d2
                px = g * px
                py = g * py
                pz = g * pz
            elif kind == TERM_VELOCITY_CONSENSUS:
                vx, vy = v[i, 0], v[i, 1]
                vz = v[i, 2] if three else 0.0
                for j in range(n_agents):
                    px += vx - v[j, 0]
                    py += vy - v[j, 1]
                    if three:
                        pz += vz - v[j, 2]
                px = -g * px
                py = -g * py
                pz = -g * pz
            elif kind == TERM_RING_SPRING:
                ox = rx - rl[0]
                oy = ry - rl[1]
                oz = rz - rl[2] if three else 0.0
                s = 0.0
                s += ox * ox
                s += oy * oy
                if three:
                    s += oz * oz
                dist = math.sqrt(s)
                stretch = dist - term_par[k, 0]
                px = -g * (ox / dist * stretch)
                py = -g * (oy / dist * stretch)
                pz = -g * (oz / dist * stretch)
            elif kind == TERM_VELOCITY_MATCH:
                px = -g * (v[i, 0] - vl[0])
                py = -g * (v[i, 1] - vl[1])
                if three:
                    pz = -g * (v[i, 2] - vl[2])
            elif kind == TERM_OFFSET_SPRING:
                sx, sy = term_vec[k, i, 0], term_vec[k, i, 1]     # the slot, world frame
                sz = term_vec[k, i, 2] if three else 0.0
                if term_par[k, 0] != 0.0:                          # heading frame: turn it
                    s = 0.0
                    s += vl[0] * vl[0]
                    s += vl[1] * vl[1]
                    speed = math.sqrt(s)
                    if speed > 0.0:
                        cos = vl[0] / speed
                        sin = vl[1] / speed
                    else:
                        cos = 1.0
                        sin = 0.0
                    sx, sy = cos * sx - sin * sy, sin * sx + cos * sy
                px = -g * ((rx - rl[0]) - sx)
                py = -g * ((ry - rl[1]) - sy)
                if three:
                    pz = -g * ((rz - rl[2]) - sz)
            else:  # TERM_OBSTACLE
                for o in range(n_obs):
                    w = strength[k, i, o]
                    px += odir[o, i, 0] * w
                    py += odir[o, i, 1] * w
                    if three:
                        pz += odir[o, i, 2] * w
                px = g * px
                py = g * py
                pz = g * pz
            if k == 0:
                ax, ay, az = px, py, pz
            else:
                ax = ax + px
                ay = ay + py
                az = az + pz
        clipped = False
        if limited:
            s = 0.0
            s += ax * ax
            s += ay * ay
            if three:
                s += az * az
            norm = math.sqrt(s)
            if norm > limit:
                clipped = True
                ax = ax / norm * limit
                ay = ay / norm * limit
                az = az / norm * limit
        acc[i, 0] = ax
        acc[i, 1] = ay
        if three:
            acc[i, 2] = az
        sat[i] = clipped


@njit(cache=True, error_model="numpy", **_NO_REFCOUNT)
def _propagate(r, v, a, ipar, fpar, rn, vn):
    """Dynamics step then speed limit; ``rn``/``vn`` may alias ``r``/``v``."""
    n_agents, dim = r.shape
    kind = ipar[I_DYN]
    dt = fpar[F_DT]
    for i in range(n_agents):
        for d in range(dim):
            ri, vi, ui = r[i, d], v[i, d], a[i, d]
            if kind == DYN_ZOH:
                rn[i, d] = ri + vi * dt + ui * fpar[F_DT2_HALF]
                vn[i, d] = vi + ui * dt
            elif kind == DYN_ZOH_DRAG:
                rn[i, d] = ri + vi * fpar[F_PHI1] + ui * fpar[F_PHI2]
                vn[i, d] = vi * fpar[F_DECAY] + ui * fpar[F_PHI1]
            else:  # DYN_RK4
                c = fpar[F_DRAG]
                half = fpar[F_HALF_DT]
                k1r = vi
                k1v = ui - c * vi
                k2r = vi + half * k1v
                k2v = ui - c * k2r
                k3r = vi + half * k2v
                k3v = ui - c * k3r
                k4r = vi + dt * k3v
                k4v = ui - c * k4r
                sixth = fpar[F_SIXTH_DT]
                rn[i, d] = ri + sixth * (k1r + 2.0 * k2r + 2.0 * k3r + k4r)
                vn[i, d] = vi + sixth * (k1v + 2.0 * k2v + 2.0 * k3v + k4v)
        if ipar[I_HAS_SPEED] == 1:
            s = 0.0
            for d in range(dim):
                s += vn[i, d] * vn[i, d]
            speed = math.sqrt(s)
            limit = fpar[F_MAX_SPEED]
            if speed > limit:
                for d in range(dim):
                    vn[i, d] = vn[i, d] / speed * limit


@njit(cache=True, error_model="numpy", **_NO_REFCOUNT)
def _velocity_error(v, vl, pair_buf, lag_buf, stack, left):
    """formation_velocity_error with numpy's summation order."""
    n_agents, dim = v.shape
    p = 0
    for i in range(n_agents):
        for j in range(i + 1, n_agents):
            for d in range(dim):
                x = v[i, d] - v[j, d]
                pair_buf[p] = x * x
                p += 1
    q = 0
    for i in range(n_agents):
        for d in range(dim):
            x = v[i, d] - vl[d]
            lag_buf[q] = x * x
            q += 1
    spread = math.sqrt(0.0 + _pairwise_sum(pair_buf, 0, p, stack, left))
    return spread + math.sqrt(0.0 + _pairwise_sum(lag_buf, 0, q, stack, left))


@njit(cache=True, error_model="numpy")
def _simulate_one(b, positions, velocities, gains, tune, switch, term_kind, term_par, term_vec,
                  points, units, arrive, centers, radii, check_kind, check_par, metric_kind, fpar,
                  ipar, out_values, out_ints):
    """Candidate ``b`` from its first step to its stop; writes row ``b`` of the outputs.

    ``out_values[b]``: the settling value, every other metric in order, then
    the settling metric's partial value. ``out_ints[b]``: settled, index of
    the failed check (-1: none), observed steps.
    """
    n_agents, dim = positions.shape[1], positions.shape[2]
    n_obs = centers.shape[0]
    n_metrics = metric_kind.shape[0]
    n_checks = check_kind.shape[0]
    steps = ipar[I_STEPS]
    dt = fpar[F_DT]
    paper = ipar[I_ORDER] == ORDER_PAPER
    sched = ipar[I_SCHED]
    settle = ipar[I_SETTLE]
    tolerance = fpar[F_TOLERANCE]
    has_cap = ipar[I_HAS_CAP] == 1
    cap = fpar[F_CAP]

    # state k ("cur") and, in paper order, state k+1 ("nxt")
    r_cur = positions[b].copy()
    v_cur = velocities[b].copy()
    r_nxt = np.empty_like(r_cur)
    v_nxt = np.empty_like(v_cur)
    a_cur = np.zeros_like(r_cur)
    a_nxt = np.zeros_like(r_cur)
    sat_cur = np.zeros(n_agents, dtype=np.bool_)
    sat_nxt = np.zeros(n_agents, dtype=np.bool_)
    rl_cur = np.empty(dim)
    vl_cur = np.empty(dim)
    rl_nxt = np.empty(dim)
    vl_nxt = np.empty(dim)
    od = np.empty((n_obs, n_agents))
    odir = np.empty((n_obs, n_agents, dim))
    passed = np.zeros(n_obs, dtype=np.bool_)
    # obstacle strengths by term, agent, obstacle; the call of numpy's power loop on
    # pow_work: bases [0, n), the exponent [n], results [n + 1, 2 n + 1) for n = A O
    strength = np.zeros((term_kind.shape[0], n_agents, n_obs))
    pow_work = np.zeros(2 * n_agents * n_obs + 1)
    pow_call = np.zeros(7, dtype=np.int64)     # args[3], dimensions[1], steps[3]
    pow_call[0] = pow_work.ctypes.data
    pow_call[4] = 8
    pow_call[5] = 0                            # a scalar exponent, as ``array ** power``
    pow_call[6] = 8
    pair_buf = np.empty(max(n_agents * (n_agents - 1) // 2 * dim, 1))
    lag_buf = np.empty(n_agents * dim)
    sum_stack = np.zeros((3, 64), dtype=np.int64)      # scratch of _pairwise_sum
    sum_left = np.zeros(64)
    values = np.empty(n_metrics)
    for m in range(n_metrics):
        kind = metric_kind[m]
        values[m] = np.inf if kind == METRIC_MIN_AGENT or kind == METRIC_MIN_OBSTACLE else 0.0
    sw = switch[b]
    avoiding = False                     # schedule state (latched / avoiding)
    s_value = 0.0 if settle == SETTLE_PAPER else np.nan
    s_done = False
    s_switch = np.nan                    # hold-band state
    s_passage = np.nan
    s_entered = np.nan
    s_elapsed = 0.0

    t_cur = 0 * dt
    lod, lp_cur, close_cur, clear_cur = _context(t_cur, r_cur, rl_cur, vl_cur, ipar, fpar, points,
                                                 units, arrive, centers, radii, od, odir, passed)
    t_nxt, lp_nxt, close_nxt, clear_nxt = t_cur, lp_cur, close_cur, clear_cur
    reason = -1
    finished_at = -1
    for step in range(steps):
        if paper:
            # propagate with u_k; choose the mode and u_{k+1} at k+1; observe k
            _propagate(r_cur, v_cur, a_cur, ipar, fpar, r_nxt, v_nxt)
            t_nxt = (step + 1) * dt
            lod, lp_nxt, close_nxt, clear_nxt = _context(t_nxt, r_nxt, rl_nxt, vl_nxt, ipar, fpar,
                                                         points, units, arrive, centers, radii,
                                                         od, odir, passed)
            lp_sched = lp_nxt
        else:
            lp_sched = lp_cur
        # the schedule sees the context being controlled (k+1 in paper order, k in standard)
        if sched == SCHED_LATCHED:
            avoiding = avoiding or lod < sw
        elif sched == SCHED_HYSTERESIS:
            near = lod < sw
            clear = lp_sched and lod > sw + fpar[F_HYSTERESIS]
            avoiding = (avoiding or near) and not clear
        mode = 1 if avoiding else 0
        if paper:
            _control(b, mode, r_nxt, v_nxt, rl_nxt, vl_nxt, od, odir, radii, term_kind, term_par,
                     term_vec, gains, tune, ipar, fpar, a_nxt, sat_nxt, strength, pow_work,
                     pow_call)
        else:
            _control(b, mode, r_cur, v_cur, rl_cur, vl_cur, od, odir, radii, term_kind, term_par,
                     term_vec, gains, tune, ipar, fpar, a_cur, sat_cur, strength, pow_work,
                     pow_call)

        # -- observe the state at step k: checks in order, then every metric --
        for c in range(n_checks):
            kind = check_kind[c]
            if kind == CHECK_SEPARATION:
                hit = close_cur < check_par[c]
            elif kind == CHECK_CLEARANCE:
                hit = n_obs > 0 and clear_cur < check_par[c]
            else:  # CHECK_FINITE
                hit = False
                for i in range(n_agents):
                    for d in range(dim):
                        if not (math.isfinite(r_cur[i, d]) and math.isfinite(v_cur[i, d])):
                            hit = True
            if hit:
                reason = c
                break
        settled = _velocity_error(v_cur, vl_cur, pair_buf, lag_buf, sum_stack, sum_left) < tolerance
        if settle == SETTLE_PAPER:
            s_done = s_done or (lp_cur and settled)
            if not s_done and mode > 0 and not settled:
                s_value += dt
            partial = s_value
        else:  # SETTLE_HOLD
            if s_switch != s_switch and mode > 0:
                s_switch = t_cur
            if s_passage != s_passage and lp_cur:
                s_passage = t_cur
            inside = lp_cur and settled
            if inside and s_entered != s_entered:
                s_entered = t_cur
            if not inside:
                s_entered = np.nan
            held = inside and not s_done and (t_cur - s_entered >= fpar[F_HOLD_SLACK])
            if ipar[I_TRIGGER_SWITCH] == 1:
                start = s_passage if s_switch != s_switch else s_switch
            else:
                start = s_passage
            if held:
                s_value = s_entered - start
            s_done = s_done or held
            if not s_done and start == start:
                # counted so far: to the band entry while inside, else to now (never decreases)
                s_elapsed = (s_entered if inside else t_cur) - start
            partial = s_value if s_done else s_elapsed
        for m in range(n_metrics):
            kind = metric_kind[m]
            if kind == METRIC_MIN_AGENT:
                values[m] = _nan_min(values[m], close_cur)
            elif kind == METRIC_MIN_OBSTACLE:
                if n_obs > 0:
                    values[m] = _nan_min(values[m], clear_cur)
            elif kind == METRIC_SATURATED:
                count = 0
                for i in range(n_agents):
                    if sat_cur[i]:
                        count += 1
                values[m] += count
            elif kind == METRIC_PEAK_SPEED:
                fastest = -np.inf
                for i in range(n_agents):
                    s = 0.0
                    for d in range(dim):
                        s += v_cur[i, d] * v_cur[i, d]
                    fastest = _nan_max(fastest, s)
                values[m] = _nan_max(values[m], math.sqrt(fastest))
            else:  # METRIC_EFFORT
                q = 0
                for i in range(n_agents):
                    for d in range(dim):
                        lag_buf[q] = a_cur[i, d] * a_cur[i, d]
                        q += 1
                values[m] += (0.0 + _pairwise_sum(lag_buf, 0, q, sum_stack, sum_left)) * dt
        if reason >= 0 or s_done or (has_cap and partial >= cap):
            finished_at = step + 1
            break

        if paper:
            # step k+1 becomes the current one (copied: swapping array references in the
            # loop would cost reference-count updates every step)
            for i in range(n_agents):
                for d in range(dim):
                    r_cur[i, d] = r_nxt[i, d]
                    v_cur[i, d] = v_nxt[i, d]
                    a_cur[i, d] = a_nxt[i, d]
                sat_cur[i] = sat_nxt[i]
            for d in range(dim):
                rl_cur[d] = rl_nxt[d]
                vl_cur[d] = vl_nxt[d]
            lp_cur, close_cur, clear_cur = lp_nxt, close_nxt, clear_nxt
            t_cur = t_nxt
        else:
            _propagate(r_cur, v_cur, a_cur, ipar, fpar, r_cur, v_cur)
            t_cur = (step + 1) * dt
            lod, lp_cur, close_cur, clear_cur = _context(t_cur, r_cur, rl_cur, vl_cur, ipar, fpar,
                                                         points, units, arrive, centers, radii,
                                                         od, odir, passed)

    failed = reason >= 0
    settled_run = s_done and not failed
    if finished_at < 0:
        finished_at = steps
    out_ints[b, O_SETTLED] = 1 if settled_run else 0
    out_ints[b, O_REASON] = reason
    out_ints[b, O_STEPS] = finished_at
    out_values[b, 0] = s_value if settled_run else np.nan
    for m in range(n_metrics):
        out_values[b, 1 + m] = values[m]
    if settle == SETTLE_PAPER:
        out_values[b, 1 + n_metrics] = s_value
    else:
        out_values[b, 1 + n_metrics] = s_value if s_done else s_elapsed


@njit(cache=True, nogil=True, error_model="numpy")
def _run_serial(positions, velocities, gains, tune, switch, term_kind, term_par, term_vec, points,
                units, arrive, centers, radii, check_kind, check_par, metric_kind, fpar, ipar,
                out_values, out_ints):
    for b in range(positions.shape[0]):
        _simulate_one(b, positions, velocities, gains, tune, switch, term_kind, term_par, term_vec,
                      points, units, arrive, centers, radii, check_kind, check_par, metric_kind,
                      fpar, ipar, out_values, out_ints)


@njit(cache=True, parallel=True, error_model="numpy")
def _run_parallel(workers, counter, positions, velocities, gains, tune, switch, term_kind,
                  term_par, term_vec, points, units, arrive, centers, radii, check_kind, check_par,
                  metric_kind, fpar, ipar, out_values, out_ints):
    """``workers`` threads take candidates one at a time from ``counter`` (dynamic balance)."""
    batch = positions.shape[0]
    for w in prange(workers):
        while True:
            b = _fetch_add(counter, 0, 1)
            if b >= batch:
                break
            _simulate_one(b, positions, velocities, gains, tune, switch, term_kind, term_par,
                          term_vec, points, units, arrive, centers, radii, check_kind, check_par,
                          metric_kind, fpar, ipar, out_values, out_ints)


# -- numpy's power loop ---------------------------------------------------------
#
# ``array ** p`` in numpy runs its own inner loop of ``np.power`` (on AVX-512
# machines a SIMD pow that differs from the C library's in the last bit for a
# few percent of arguments). Over a long run one such bit grows into a visibly
# different trajectory, so the obstacle term calls numpy's very loop. Its
# address is read from the ufunc object (``PyUFuncObject.functions``), and it
# is used only after it has reproduced ``np.power`` bit for bit on a test set;
# otherwise the kernels fall back to the C library's ``pow``.

_POW_LOOP: int | None = None


def _read_power_loop() -> int:
    import ctypes

    ufunc = np.power
    pointer = ctypes.sizeof(ctypes.c_void_p)
    address = id(ufunc)
    head = 2 * pointer                                       # PyObject_HEAD
    nin, nout, nargs = (ctypes.c_int * 3).from_address(address + head)
    if (nin, nout, nargs) != (2, 1, 3):
        return 0
    offset = head + 4 * ctypes.sizeof(ctypes.c_int)          # nin, nout, nargs, identity
    functions = ctypes.c_void_p.from_address(address + offset).value
    ntypes = ctypes.c_int.from_address(address + offset + 2 * pointer).value
    if not functions or ntypes != ufunc.ntypes:
        return 0
    signature = ctypes.CFUNCTYPE(None, ctypes.POINTER(ctypes.c_void_p),
                                 ctypes.POINTER(ctypes.c_ssize_t),
                                 ctypes.POINTER(ctypes.c_ssize_t), ctypes.c_void_p)
    for index, types_ in enumerate(ufunc.types):
        if types_ == "dd->d":
            loop = ctypes.c_void_p.from_address(functions + index * pointer).value
            if loop and _loop_reproduces_power(signature(loop)):
                return int(loop)
    return 0


def _loop_reproduces_power(loop) -> bool:
    """Whether ``loop`` gives ``array ** p`` bit for bit, all at once and a few values at a time."""
    import ctypes

    rng = np.random.default_rng(12345)
    bases = np.concatenate([rng.uniform(0.0, 3.0, 3000), rng.uniform(0.0, 1e3, 3000),
                            np.exp(rng.uniform(-30.0, 30.0, 3000)),
                            [0.0, -0.0, 1.0, -1.5, np.inf, -np.inf, np.nan, 5e-324, 1e308]])

    def call(exponent, out, start, n):
        pointers = (ctypes.c_void_p * 3)(bases.ctypes.data + 8 * start, exponent.ctypes.data,
                                         out.ctypes.data + 8 * start)
        loop(pointers, (ctypes.c_ssize_t * 1)(n), (ctypes.c_ssize_t * 3)(8, 0, 8), None)

    for p in (4.0, 2.0, 3.0, 0.5, -1.0, 1.0, 0.0, 2.5, 7.25):
        with np.errstate(all="ignore"):
            expected = bases ** p
        exponent = np.array([p])
        out = np.full_like(bases, 17.0)
        call(exponent, out, 0, len(bases))
        if not np.array_equal(out, expected, equal_nan=True):
            return False
        for n in (1, 2, 3):                        # as the kernel calls it: one value per obstacle
            out = np.full_like(bases, 17.0)
            for start in range(0, 150, n):
                call(exponent, out, start, n)
            if not np.array_equal(out[:150], expected[:150], equal_nan=True):
                return False
    return True


def power_loop() -> int:
    """Address of numpy's validated float64 power loop, or 0 (the C library's pow is used)."""
    global _POW_LOOP
    if _POW_LOOP is None:
        try:
            _POW_LOOP = _read_power_loop()
        except Exception:  # any surprise in numpy's layout: use the C library's pow
            _POW_LOOP = 0
    return _POW_LOOP


# -- driver --------------------------------------------------------------------

_PARALLEL_LOCK = threading.Lock()  # numba's workqueue layer must not be entered twice at once


def max_threads() -> int:
    """The most threads the fast path may use: ``NUMBA_NUM_THREADS`` (default: all cores)."""
    return int(numba.config.NUMBA_NUM_THREADS) if numba is not None else 1


def run(model: Model, params: CandidateParams, threads: int | None = None) -> Outcome:
    """Simulate every candidate of ``params`` on ``model`` with the compiled kernels.

    Same contract as :func:`formation.engine.run` without recording: an
    :class:`~formation.engine.Outcome` with the same fields and semantics.

    Parameters
    ----------
    model : Model
    params : CandidateParams
    threads : int, optional
        Worker threads (default: all, :func:`max_threads`). Results do not
        depend on it.

    Raises
    ------
    ValueError
        A component has no kernel (the message names it), or ``threads`` is
        out of range.
    """
    problems = unsupported(model)
    if problems:
        raise ValueError("the fast engine cannot run this model: " + "; ".join(problems)
                         + " (use engine='numpy')")
    limit = max_threads()
    threads = limit if threads is None else int(threads)
    if not 1 <= threads <= limit:
        raise ValueError(f"threads must be between 1 and {limit} (NUMBA_NUM_THREADS), "
                         f"got {threads}")
    packed = _pack(model, params)
    batch = packed[0].shape[0]
    n_metrics = len(model.metrics)
    out_values = np.empty((batch, 2 + n_metrics))
    out_ints = np.zeros((batch, 3), dtype=np.int64)
    workers = min(threads, batch)
    if workers <= 1:
        _run_serial(*packed, out_values, out_ints)
    else:
        with _PARALLEL_LOCK:
            previous = numba.get_num_threads()
            numba.set_num_threads(workers)
            try:
                _run_parallel(workers, np.zeros(1, dtype=np.int64), *packed, out_values, out_ints)
            finally:
                numba.set_num_threads(previous)
    names = [m.result_name for m in model.all_metrics]
    metrics = {name: out_values[:, k].copy() for k, name in enumerate(names)}
    failure = [None if k < 0 else model.checks[k].reason for k in out_ints[:, O_REASON].tolist()]
    return Outcome(metrics=metrics, settled=out_ints[:, O_SETTLED].astype(bool), failure=failure,
                   steps=out_ints[:, O_STEPS].copy(), partial=out_values[:, 1 + n_metrics].copy(),
                   traces=None)


def warmup() -> float:
    """Compile (or load from numba's cache) both drivers and find numpy's power loop.

    Returns the seconds taken. Optional: the first :func:`run` does the same.
    """
    import time

    if numba is None:
        return 0.0
    start = time.perf_counter()
    power_loop()
    empty_f1, empty_i1 = np.zeros(0), np.zeros(0, dtype=np.int64)
    # two candidates, one agent, no terms, obstacles, checks or metrics, zero steps
    args = (np.zeros((2, 1, 2)), np.zeros((2, 1, 2)), np.zeros((2, 0, 1)), np.zeros((2, 0)),
            np.zeros(2), empty_i1, np.zeros((0, 2)), np.zeros((0, 1, 2)), np.zeros((2, 2)),
            np.zeros((1, 2)), np.zeros(2), np.zeros((0, 2)), empty_f1, empty_i1, empty_f1,
            empty_i1, np.zeros(N_F), np.zeros(N_I, dtype=np.int64))
    out_values, out_ints = np.empty((2, 2)), np.zeros((2, 3), dtype=np.int64)
    _run_serial(*args, out_values, out_ints)
    with _PARALLEL_LOCK:
        _run_parallel(1, np.zeros(1, dtype=np.int64), *args, out_values, out_ints)
    return time.perf_counter() - start
