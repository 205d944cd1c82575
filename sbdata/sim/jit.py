"""numba compilation for the simulator: `kernel`, `batch_kernel`, and numpy's pairwise summation.

Every kernel is compiled once per machine and cached next to its module (numba's `cache=True`).
`error_model="numpy"` keeps numpy's semantics for division by zero (inf/nan, no exception).
No kernel uses fastmath, so LLVM may vectorise but never reorders a floating-point operation:
each number is the same bits as numpy's array expression of the same formula.
"""

from __future__ import annotations

import types
from dataclasses import dataclass

import numba
import numpy as np
from numba import njit

PARALLEL_MIN_BATCH = 32  # buildings from which a batch kernel runs on numba's threads (NUMBA_NUM_THREADS of them)

kernel = njit(cache=True, error_model="numpy")
inline_kernel = njit(cache=True, error_model="numpy", inline="always")  # for small helpers called in hot loops


@dataclass(frozen=True)
class BatchKernel:
    """A kernel over B buildings compiled twice: serial, and with its `prange` across threads.

    `kernel(batch)` is the one to call for a batch: a thread launch costs ~8 µs, worth it only for
    big batches. Buildings never interact, so both give the same bits.
    """

    serial: numba.core.registry.CPUDispatcher
    parallel: numba.core.registry.CPUDispatcher

    def __call__(self, batch: int) -> numba.core.registry.CPUDispatcher:
        return self.parallel if batch >= PARALLEL_MIN_BATCH else self.serial


def batch_kernel(fn) -> BatchKernel:
    """Compile `fn` (which loops over buildings with `numba.prange`) as a `BatchKernel`."""
    # The parallel twin needs its own name: numba's cache files are named after the function.
    twin = types.FunctionType(fn.__code__, fn.__globals__, fn.__name__ + "_parallel", fn.__defaults__, fn.__closure__)
    twin.__qualname__ = fn.__qualname__ + "_parallel"
    twin.__doc__ = fn.__doc__
    return BatchKernel(
        serial=njit(cache=True, error_model="numpy")(fn),
        parallel=njit(cache=True, error_model="numpy", parallel=True)(twin),
    )


@kernel
def _block_sum(a: np.ndarray, start: int, n: int) -> float:
    """numpy's sum of at most 128 values: a plain loop below 8, else 8 interleaved accumulators."""
    if n < 8:
        s = 0.0
        for i in range(start, start + n):
            s += a[i]
        return s
    r0, r1, r2, r3 = a[start], a[start + 1], a[start + 2], a[start + 3]
    r4, r5, r6, r7 = a[start + 4], a[start + 5], a[start + 6], a[start + 7]
    i = start + 8
    stop = start + n - n % 8
    while i < stop:
        r0 += a[i]
        r1 += a[i + 1]
        r2 += a[i + 2]
        r3 += a[i + 3]
        r4 += a[i + 4]
        r5 += a[i + 5]
        r6 += a[i + 6]
        r7 += a[i + 7]
        i += 8
    s = ((r0 + r1) + (r2 + r3)) + ((r4 + r5) + (r6 + r7))
    for j in range(i, start + n):
        s += a[j]
    return s


@kernel
def pairwise_sum(a: np.ndarray, start: int, n: int) -> float:
    """Sum of a[start:start + n] in numpy's pairwise order, bit for bit.

    numpy halves a sum of more than 128 values (the first half a multiple of 8) and adds the two
    halves' sums; this walks the same tree with an explicit stack (numba's cache and recursion do
    not mix).
    """
    if n <= 128:
        return _block_sum(a, start, n)
    depth = 64
    starts = np.empty(depth, np.int64)
    sizes = np.empty(depth, np.int64)
    right = np.zeros(depth, np.bool_)  # the frame's left half is summed, its right half is running
    left = np.empty(depth)
    top = 0
    starts[0], sizes[0] = start, n
    while True:
        if sizes[top] > 128:  # descend into the left half
            half = sizes[top] // 2
            half -= half % 8
            starts[top + 1], sizes[top + 1], right[top + 1] = starts[top], half, False
            top += 1
            continue
        value = _block_sum(a, starts[top], sizes[top])
        top -= 1
        while top >= 0 and right[top]:  # both halves done: combine and climb
            value = left[top] + value
            top -= 1
        if top < 0:
            return value
        left[top] = value  # the left half is done: run the right half
        right[top] = True
        half = sizes[top] // 2
        half -= half % 8
        starts[top + 1], sizes[top + 1], right[top + 1] = starts[top] + half, sizes[top] - half, False
        top += 1
