"""What every generated loop imports: compile options, the atomic counter, small helpers.

Editing this module changes every generated loop's file name (it is part of
their digest), so nothing stale is loaded.
"""

from __future__ import annotations

from contextlib import contextmanager

import numpy as np

from formation.kernels.jit import DRIVER, INLINE, ONE_RUN, STEP, cgutils, compiled, intrinsic
from formation.kernels.jit import njit, types

__all__ = ["DRIVER_CACHED", "INLINE", "ONE_RUN", "STEP", "STEP_CALLBACK", "STEP_SIGNATURE",
           "compiled", "ONE_RUN_INLINE", "scalar_loops", "fetch_add", "view", "call_step",
           "put", "zeros", "zeros_bool", "zeros_int", "advance", "advance_rows",
           "power_workspace", "njit"]

#: one candidate's run (allocates its buffers), inlined into the drivers: numba optimises
#: each function again with everything it calls linked in, so a level less is a pass less;
#: the allocators below, inlined where a run allocates
ONE_RUN_INLINE = {**ONE_RUN, "inline": "always"}
#: the driver (and everything it calls) goes to numba's disk cache; it releases the GIL, so
#: that threads run it at once (one compiled driver serves one thread or many)
DRIVER_CACHED = {**DRIVER, "cache": True}
#: the step loop, a C callback of the frame's address (:mod:`formation.engine.fast.frame`) that
#: returns the observed steps; cached on disk, without reference counting
STEP_CALLBACK = {**STEP, "cache": True}
STEP_SIGNATURE = types.int64(types.CPointer(types.int64)) if types is not None else None


@contextmanager
def scalar_loops():
    """LLVM's loop vectorizer off while a generated loop compiles (numba reads
    ``numba.config.LOOP_VECTORIZE`` when it optimises each function).

    The loops of a step run over a few agents and two or three coordinates; the
    vectorizer gives each a vector body, a scalar remainder and run-time checks,
    which made the paper's step 7 % slower and its compile 1.2 s longer. Without
    fast-math LLVM reorders no floating-point operation either way, and without
    the vectorizer every math call stays the scalar one, so the numbers are the
    numpy engine's. The switch is process-wide, so it is held under numba's
    compiler lock: no other thread compiles while it is off, and threads that
    hold it in turn restore it in turn. Part of this module, so part of every
    loop's digest.
    """
    import numba
    from numba.core.compiler_lock import global_compiler_lock

    with global_compiler_lock:
        previous = numba.config.LOOP_VECTORIZE
        numba.config.LOOP_VECTORIZE = 0
        try:
            yield
        finally:
            numba.config.LOOP_VECTORIZE = previous


@intrinsic
def fetch_add(typingctx, array, index, value):
    """Atomically ``old = array[index]; array[index] += value; return old`` (int64)."""
    sig = types.int64(array, types.intp, types.int64)

    def codegen(context, builder, signature, args):
        array_type = signature.args[0]
        view = context.make_array(array_type)(context, builder, args[0])
        pointer = cgutils.get_item_pointer(context, builder, array_type, view, [args[1]])
        return builder.atomic_rmw("add", pointer, args[2], "seq_cst")

    return sig, codegen


@intrinsic
def view(typingctx, address, shape, dtype):
    """A C-contiguous array of ``dtype`` and ``shape`` (a tuple) over the memory at ``address``
    (an int64 address, or a pointer: the frame the step loop receives), owned by someone
    else: the step loop's view of the frame and of an array of the frame."""
    ndim = len(shape)
    array_type = types.Array(dtype.dtype, ndim, "C")

    def codegen(context, builder, signature, args):
        array = context.make_array(array_type)(context, builder)
        item = context.get_data_type(array_type.dtype).as_pointer()
        itemsize = context.get_constant(types.intp, context.get_abi_sizeof(item.pointee))
        dims = cgutils.unpack_tuple(builder, args[1], ndim)
        strides, stride = [], itemsize
        for dim in reversed(dims):
            strides.insert(0, stride)
            stride = builder.mul(stride, dim)
        data = (builder.bitcast(args[0], item) if isinstance(signature.args[0], types.CPointer)
                else builder.inttoptr(args[0], item))
        context.populate_array(array, data=data, shape=dims, strides=strides,
                               itemsize=itemsize, meminfo=None)
        return array._getvalue()

    return array_type(address, shape, dtype), codegen


@intrinsic
def call_step(typingctx, address, frame, owners):
    """Call the step loop compiled at ``address`` (int64) on ``frame`` (int64 array); its
    observed steps.

    ``owners``, not read: a tuple of the arrays the frame points into. numba
    may free a variable after its last use (``numba.core.postproc``), so an
    array whose last use is writing its address into the frame could be
    freed before the loop runs; passed here, every one lives until the call
    returns.
    """
    from llvmlite import ir

    sig = types.int64(types.int64, frame, owners)

    def codegen(context, builder, signature, args):
        function = ir.FunctionType(ir.IntType(64), [ir.IntType(64).as_pointer()])
        pointer = builder.inttoptr(args[0], function.as_pointer())
        data = context.make_array(signature.args[1])(context, builder, args[1]).data
        return builder.call(pointer, [data])

    return sig, codegen


@compiled(ONE_RUN_INLINE)
def put(frame, at, array):
    """``array``'s address and shape into ``frame[at:at + 4]``; the loop views it as
    C-contiguous, so any other array is refused."""
    if not array.flags.c_contiguous:
        raise ValueError("the step loop's frame takes C-contiguous arrays only")
    frame[at] = array.ctypes.data
    for d in range(array.ndim):
        frame[at + 1 + d] = array.shape[d]


@compiled(INLINE)
def advance(state, sat, leader, commands):
    """Step k+1 becomes step k: ``state`` rows 3-4 (and 5 if ``commands``) over rows 0-1 (2),
    ``sat`` row 1 over row 0 (if ``commands``), ``leader`` rows 2-3 over rows 0-1."""
    for i in range(state.shape[1]):
        for d in range(state.shape[2]):
            state[0, i, d] = state[3, i, d]
            state[1, i, d] = state[4, i, d]
            if commands:
                state[2, i, d] = state[5, i, d]
        if commands:
            sat[0, i] = sat[1, i]
    for d in range(leader.shape[1]):
        leader[0, d] = leader[2, d]
        leader[1, d] = leader[3, d]


@compiled(INLINE)
def advance_rows(record):
    """Row 1 of ``record`` (2, R, A) over row 0: the next step's record becomes the step's."""
    for j in range(record.shape[1]):
        for i in range(record.shape[2]):
            record[0, j, i] = record[1, j, i]


#: the buffers of one candidate's run all come from these three, zeroed (numba compiles an
#: implementation of ``np.zeros`` or ``np.empty`` for each shape type, literal size and dtype
#: it meets, about 0.2 s each; ``n + 0`` drops a literal size's own type); the loop reshapes
#: them
@compiled(ONE_RUN_INLINE)
def zeros(n):
    """``np.zeros(n)`` (float64)."""
    return np.zeros(n + 0)


@compiled(ONE_RUN_INLINE)
def zeros_bool(n):
    """``np.zeros(n, dtype=np.bool_)``."""
    return np.zeros(n + 0, dtype=np.bool_)


@compiled(ONE_RUN_INLINE)
def zeros_int(n):
    """``np.zeros(n, dtype=np.int64)``."""
    return np.zeros(n + 0, dtype=np.int64)


@compiled(ONE_RUN)
def power_workspace(loop, n):
    """``(loop, work, call)`` for :func:`formation.kernels.npmath.array_power` of up to ``n``
    values: bases [0, n), the exponent [n], results [n + 1, 2 n + 1); the call's
    (args[3], dimensions[1], steps[3]) as numpy's ufunc loop takes them."""
    work = zeros(2 * n + 1)
    call = zeros_int(7)
    call[0] = work.ctypes.data
    call[4] = 8
    call[5] = 0                            # a scalar exponent, as ``array ** power``
    call[6] = 8
    return loop, work, call
