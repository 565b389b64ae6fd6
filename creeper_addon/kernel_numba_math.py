"""What every compiled part of the numba backend shares: its one compile setting, and numpy's own
rules for min, max and sums, so that compiled loops give numpy's results."""

from __future__ import annotations

import numba
import numpy as np

jit = numba.njit(cache=True, error_model="numpy", fastmath=False, nogil=True)
"""Compiled once and cached (NUMBA_CACHE_DIR, see backend.set_cache_dir). No fastmath: LLVM then
fuses no multiply-add and reorders no sum, so results do not change between machines. numpy's
error model: a division by zero gives inf or NaN, as in numpy, instead of raising."""
uncounted = numba.njit(cache=True, error_model="numpy", fastmath=False, nogil=True, _nrt=False)
"""jit for a part run at every step, which allocates nothing: compiled without numba's reference
counts, whose atomic increments, one per array at every call, cost more than the step's own
arithmetic (they took a quarter of the time)."""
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
        return _block_sum(a, start, n)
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
