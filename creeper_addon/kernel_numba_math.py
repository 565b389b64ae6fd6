"""What every compiled part of the numba backend shares: its one compile setting, and numpy's own
rules for min, max and sums, so that compiled loops give numpy's results."""

from __future__ import annotations

import ctypes
import math
import sys

import numba
import numpy as np
from llvmlite import ir
from numba.core import types
from numba.extending import intrinsic

jit = numba.njit(cache=True, error_model="numpy", fastmath=False, nogil=True, _nrt=True,
                 forceinline=False)
"""Compiled once and cached (NUMBA_CACHE_DIR, see backend.set_cache_dir). No fastmath: LLVM then
fuses no multiply-add and reorders no sum, so results do not change between machines. numpy's
error model: a division by zero gives inf or NaN, as in numpy, instead of raising."""
# A literal argument (a constant such as 0) compiles a function once more than its variable
# twin, so the kernel passes its counters as np.int64: one signature each, a shorter first compile.
# _nrt and forceinline are set on every decorator: numba hands an unset one down from the function
# being compiled to every function first compiled within it, so that a function's code would
# depend on which caller compiled it first (the step would inline the self-contact, say).
uncounted = numba.njit(cache=True, error_model="numpy", fastmath=False, nogil=True, _nrt=False,
                       forceinline=False)
"""jit for a part run at every step, which allocates nothing: compiled without numba's reference
counts, whose atomic increments, one per array at every call, cost more than the step's own
arithmetic (they took a quarter of the time)."""
uncounted_inline = numba.njit(cache=True, error_model="numpy", fastmath=False, nogil=True,
                              _nrt=False, forceinline=True)
"""uncounted, and inlined by LLVM into its caller, so that a call passes no arguments: numba
passes every array as its ~10 fields, and the step's ~40 arrays took ~250 pushes per call, an
eighth of the kernel's time. Compiled on its own still, unlike inline."""
inline = numba.njit(cache=True, error_model="numpy", fastmath=False, nogil=True, inline="always")
"""jit for a small part of a step, inlined into it."""


@jit
def minimum(a, b):
    """np.minimum of two floats: a NaN in either gives NaN."""
    return a if (a <= b or a != a) else b


@jit
def maximum(a, b):
    """np.maximum of two floats: a NaN in either gives NaN."""
    return a if (a >= b or a != a) else b


@jit
def pairwise_sum(a, start, n):
    """Σ a[start:start + n] added as numpy adds a contiguous row (its pairwise summation: eight
    running sums in a block of up to 128, a longer row split in halves of whole eights), so that
    a row sum equals numpy's. The halves are walked with a stack, not by recursion, which numba's
    cache does not load back."""
    if n <= _BLOCK:
        return _block_sum(a, np.int64(start), n)     # one signature: see below
    first = np.empty(64, dtype=np.int64)        # a stack of halves being summed
    count = np.empty(64, dtype=np.int64)
    left = np.empty(64)
    left_done = np.zeros(64, dtype=np.bool_)
    depth = 0
    first[0], count[0] = start, n
    while True:
        m = count[depth]
        if m > _BLOCK:
            half = m // 2
            half -= half % 8
            left_done[depth] = False
            depth += 1
            first[depth], count[depth] = first[depth - 1], half
            continue
        total = _block_sum(a, first[depth], m)
        while True:     # hand the finished sum to the halves above it
            if depth == 0:
                return total
            depth -= 1
            if not left_done[depth]:
                left[depth], left_done[depth] = total, True
                half = count[depth] // 2
                half -= half % 8
                first[depth + 1] = first[depth] + half
                count[depth + 1] = count[depth] - half
                depth += 1
                break
            total = left[depth] + total


_BLOCK = 128


@jit
def _block_sum(a, start, n):
    if n < 8:
        total = 0.0
        for k in range(start, start + n):
            total += a[k]
        return total
    r0, r1, r2, r3 = a[start], a[start + 1], a[start + 2], a[start + 3]
    r4, r5, r6, r7 = a[start + 4], a[start + 5], a[start + 6], a[start + 7]
    k = 8
    while k < n - n % 8:
        b = start + k
        r0 += a[b]
        r1 += a[b + 1]
        r2 += a[b + 2]
        r3 += a[b + 3]
        r4 += a[b + 4]
        r5 += a[b + 5]
        r6 += a[b + 6]
        r7 += a[b + 7]
        k += 8
    total = ((r0 + r1) + (r2 + r3)) + ((r4 + r5) + (r6 + r7))
    while k < n:
        total += a[start + k]
        k += 1
    return total


class _UFuncHead(ctypes.Structure):
    """The head of numpy's PyUFuncObject (numpy/ufuncobject.h, the same in numpy 1.x and 2.x)."""
    _fields_ = [("ob_refcnt", ctypes.c_ssize_t), ("ob_type", ctypes.c_void_p),
                ("nin", ctypes.c_int), ("nout", ctypes.c_int), ("nargs", ctypes.c_int),
                ("identity", ctypes.c_int), ("functions", ctypes.POINTER(ctypes.c_void_p)),
                ("data", ctypes.POINTER(ctypes.c_void_p)), ("ntypes", ctypes.c_int),
                ("reserved1", ctypes.c_int), ("name", ctypes.c_char_p),
                ("types", ctypes.POINTER(ctypes.c_char))]


_LOOP = ctypes.CFUNCTYPE(None, ctypes.POINTER(ctypes.c_void_p), ctypes.POINTER(ctypes.c_ssize_t),
                         ctypes.POINTER(ctypes.c_ssize_t), ctypes.c_void_p)


def numpy_tanh_loop() -> np.ndarray:
    """numpy's own float64 tanh loop as [function address, its data], or [0, 0] where it cannot
    be found or does not give np.tanh's results (see tanh_in_place).

    numpy computes tanh with its own SIMD code on most x86 and ARM machines, which rounds some
    inputs one bit differently from the C library's tanh that numba calls; through this loop the
    compiled controller rounds as the numpy one does, and the two backends agree bit for bit."""
    if sys.implementation.name != "cpython" or not getattr(sys, "_is_gil_enabled", _true)():
        return np.zeros(2, dtype=np.int64)      # another object head than _UFuncHead's
    head = _UFuncHead.from_address(id(np.tanh))
    double = np.dtype(np.float64).num
    if head.name != b"tanh" or (head.nin, head.nout, head.nargs) != (1, 1, 2):
        return np.zeros(2, dtype=np.int64)
    for k in range(head.ntypes):
        if ord(head.types[2 * k]) == double and ord(head.types[2 * k + 1]) == double:
            loop = np.array([head.functions[k] or 0, head.data[k] or 0], dtype=np.int64)
            if loop[0] and _same_as_numpy(loop):
                return loop
    return np.zeros(2, dtype=np.int64)


def _true() -> bool:
    return True


def _same_as_numpy(loop) -> bool:
    """Whether the loop gives np.tanh's results, bit for bit, on a spread of inputs."""
    x = np.concatenate([np.linspace(-25.0, 25.0, 20001), [0.0, -0.0, 1e-300, -1e-20, 710.0,
                                                         -710.0, np.inf, -np.inf]])
    out = np.empty_like(x)
    args = (ctypes.c_void_p * 2)(x.ctypes.data, out.ctypes.data)
    dims = (ctypes.c_ssize_t * 1)(x.size)
    steps = (ctypes.c_ssize_t * 2)(8, 8)
    _LOOP(int(loop[0]))(args, dims, steps, ctypes.c_void_p(int(loop[1])))
    return bool(np.array_equal(out, np.tanh(x)))


@intrinsic
def _call_loop(typingctx, loop, args, dims, steps, data):
    """Call a numpy inner loop at address `loop` with the addresses of its arguments."""
    sig = types.void(types.int64, types.int64, types.int64, types.int64, types.int64)

    def codegen(context, builder, signature, values):
        pointer = ir.IntType(8).as_pointer()
        function = ir.FunctionType(ir.VoidType(), [pointer] * 4)
        call = builder.inttoptr(values[0], function.as_pointer())
        builder.call(call, [builder.inttoptr(v, pointer) for v in values[1:]])
        return context.get_dummy_value()
    return sig, codegen


@uncounted
def tanh_in_place(values, count, loop, frame):
    """values[:count] = tanh(values[:count]), with numpy's loop (see numpy_tanh_loop) or, where
    it was not found (loop[0] == 0), the C library's. `frame` (int64, 5) holds the loop's
    argument block."""
    if count == 0:
        return
    if loop[0] == 0:
        for k in range(count):
            values[k] = math.tanh(values[k])
        return
    frame[0] = values.ctypes.data       # char *args[2]: in place, in and out the same
    frame[1] = values.ctypes.data
    frame[2] = count                    # dimensions[1]
    frame[3] = 8                        # steps[2]
    frame[4] = 8
    base = frame.ctypes.data
    _call_loop(loop[0], base, base + 16, base + 24, loop[1])
