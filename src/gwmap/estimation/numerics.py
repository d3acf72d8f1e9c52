"""Scalar operations for compiled loops that must give the bits of the Python or
NumPy code they stand for.

* :func:`fma`: a * b + c rounded once. OpenBLAS's small products (the scatter
  matrix ``c.T @ c``, a matrix-vector product with two columns) and numba's
  ``fastmath`` accumulation ``acc += a * b`` are fused multiply-adds; a loop that
  replaces them must fuse the same way.
* :func:`py_max`, :func:`py_min`: Python's ``max(a, b)`` / ``min(a, b)``, which
  keep the first argument on a tie (the sign of a zero, a NaN, stay as Python's).
* :func:`remainder`: ``math.remainder`` (IEEE remainder), CPython's exact algorithm.
"""

import math

from llvmlite import ir
from numba import njit, types
from numba.core import cgutils
from numba.extending import intrinsic
import numpy as np

__all__ = ["fma", "py_max", "py_min", "remainder"]


@intrinsic
def fma(typingctx, a, b, c):
    """a * b + c with one rounding (llvm.fma.f64), for float64 arguments."""
    sig = types.float64(types.float64, types.float64, types.float64)

    def codegen(context, builder, signature, args):
        dbl = ir.DoubleType()
        fn = cgutils.get_or_insert_function(builder.module, ir.FunctionType(dbl, [dbl, dbl, dbl]), "llvm.fma.f64")
        return builder.call(fn, args)

    return sig, codegen


@njit(cache=True)
def py_max(a, b):
    """Python's max(a, b): the first unless the second is larger."""
    return b if b > a else a


@njit(cache=True)
def py_min(a, b):
    """Python's min(a, b): the first unless the second is smaller."""
    return b if b < a else a


@njit(cache=True)
def remainder(x, y):
    """``math.remainder(x, y)`` for finite x and finite y != 0 (CPython's algorithm:
    every step is exact)."""
    absx, absy = abs(x), abs(y)
    m = np.fmod(absx, absy)
    c = absy - m
    if m < c:
        r = m
    elif m > c:
        r = -c
    else:  # halfway: the even multiple
        r = m - 2.0 * np.fmod(0.5 * (absx - m), absy)
    return math.copysign(1.0, x) * r
