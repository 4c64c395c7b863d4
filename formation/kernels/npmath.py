"""numpy's arithmetic for kernels that must match a numpy method bit for bit (public).

* ``np.minimum`` / ``np.maximum`` (nan-propagating): :func:`nan_min`, :func:`nan_max`.
* ``np.add.reduce`` of a contiguous run: numpy's pairwise summation
  (:func:`pairwise_sum`: :func:`block_sum` inline, :func:`pairwise_sum_run` beyond 128 values).
* ``array ** p`` for a whole ``p`` (0 to 64): by repeated squaring in both
  (:func:`whole_power` for numpy arrays, :func:`whole_power_of` in a kernel),
  the same products in the same order, so identical on every machine and a
  hundred times cheaper in a kernel than a call of numpy's loop (below).
* ``array ** p`` for any other ``p``: numpy runs its own inner loop of ``np.power`` (on AVX-512
  machines a SIMD pow that differs from the C library's in the last bit for a
  few percent of arguments). Over a long run one such bit grows into a
  visibly different trajectory, so the obstacle term calls numpy's very loop
  (:func:`array_power`). Its address is read from the ufunc object
  (``PyUFuncObject.functions``), and it is used only after it has reproduced
  ``np.power`` bit for bit on a test set (:func:`power_loop`); otherwise the
  kernels fall back to the C library's ``pow``.
"""

from __future__ import annotations

import numpy as np

from formation.kernels.jit import INLINE, STEP, compiled, intrinsic, types


@intrinsic
def call_ufunc_loop(typingctx, address, call):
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


@compiled(STEP)
def nan_min(a, b):
    """``np.minimum``: nan if either is nan."""
    if a != a or b != b:
        return np.nan
    return a if a <= b else b


@compiled(STEP)
def nan_max(a, b):
    """``np.maximum``: nan if either is nan."""
    if a != a or b != b:
        return np.nan
    return a if a >= b else b


@compiled(INLINE)
def block_sum(a, start, n):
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


@compiled({**STEP, "cache": True})
def pairwise_sum_run(a, start, n, stack, left):
    """numpy's pairwise summation of ``a[start:start + n]`` (``np.add.reduce`` of a contiguous run).

    Above 128 values numpy splits the run in two halves (the first a multiple
    of 8 long) and adds the halves' sums; done here with an explicit stack
    (``stack`` int64 (3, 64), ``left`` float64 (64,), the caller's scratch),
    since numba's disk cache does not handle recursive functions.
    """
    if n <= 128:
        return block_sum(a, start, n)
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
        value = block_sum(a, cur_start, cur_n)
        while top > 0 and stage[top - 1] == 1:  # both halves known: combine and go up
            top -= 1
            value = left[top] + value
        if top == 0:
            return value
        left[top - 1] = value                  # a left half is done: do its right half
        stage[top - 1] = 1
        cur_start, cur_n = right_start[top - 1], right_n[top - 1]


@compiled(INLINE)
def pairwise_sum(a, start, n, sum_workspace):
    """``np.add.reduce(a[start:start + n])`` bit for bit: numpy's pairwise summation.

    A block of up to 128 values inline, a longer run out of line;
    ``sum_workspace`` is the context's (``reads=("sum_workspace", ...)``).
    """
    if n <= 128:
        return block_sum(a, start, n)
    stack, left = sum_workspace
    # "+ 0" drops a literal type, so the out-of-line run compiles once, not per literal
    return pairwise_sum_run(a, start + 0, n + 0, stack, left)


def compile_cached() -> None:
    """Compile (or load from numba's disk cache) :func:`pairwise_sum_run` for the arrays a
    step loop passes it (1-D float64, the sum workspace's int64 (3, 64) and float64 (64,)).

    A first compile runs this while a second process compiles the step loop
    (:mod:`formation.engine.fast.aside`), which then loads the function from the
    cache instead of compiling it too. The two processes write the same
    entry of numba's index (one signature), the helper about seconds later.
    """
    if types is None:  # pragma: no cover - only without numba
        return
    vector, table = types.Array(types.float64, 1, "C"), types.Array(types.int64, 2, "C")
    pairwise_sum_run.compile((vector, types.int64, types.int64, table, vector))


@compiled(INLINE)
def array_power(power_workspace, values, n, exponent):
    """``values[:n] = values[:n] ** exponent`` in place, bit for bit as numpy's ``array ** p``.

    Runs numpy's own inner loop of ``np.power`` (see the module docstring)
    when it was found and verified, else the C library's pow;
    ``power_workspace`` is the context's (``reads=("power_workspace", ...)``),
    sized for ``n <= A * max(O, A)``.
    """
    loop, work, call = power_workspace
    if loop == 0:
        for k in range(n):
            values[k] = values[k] ** exponent
        return
    for k in range(n):
        work[k] = values[k]
    work[n] = exponent
    call[1] = call[0] + 8 * n
    call[2] = call[1] + 8
    call[3] = n
    call_ufunc_loop(loop, call)
    for k in range(n):
        values[k] = work[n + 1 + k]


#: the largest whole exponent :func:`whole_power` takes (beyond, use ``**``)
WHOLE_POWER_MAX = 64


def is_whole_power(exponent: float) -> bool:
    """Whether ``exponent`` is a whole number from 0 to :data:`WHOLE_POWER_MAX`."""
    return float(exponent).is_integer() and 0 <= exponent <= WHOLE_POWER_MAX


def whole_power(values: np.ndarray, exponent: int) -> np.ndarray:
    """``values ** exponent`` for a whole ``exponent`` by repeated squaring (any shape).

    The products are those of :func:`whole_power_of`, in the same order: a
    kernel that uses it matches this bit for bit, on every machine (``**``
    goes through the platform's pow, which differs between machines in the
    last bit for a few percent of arguments).
    """
    exponent = int(exponent)
    if not is_whole_power(exponent):
        raise ValueError(f"whole_power takes exponents 0 to {WHOLE_POWER_MAX}, got {exponent}")
    result = np.ones_like(values, dtype=float)
    square = np.asarray(values, dtype=float)
    while exponent > 0:
        if exponent & 1:
            result = result * square
        exponent >>= 1
        if exponent:
            square = square * square
    return result


@compiled(STEP)
def whole_power_of(value, exponent):
    """:func:`whole_power` of one value: ``value ** exponent``, ``exponent`` a whole number."""
    result = 1.0
    square = value
    q = exponent
    while q > 0:
        if q & 1:
            result = result * square
        q >>= 1
        if q:
            square = square * square
    return result


# -- numpy's power loop ---------------------------------------------------------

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
