"""Arithmetic for compiled code that gives Python's numbers bit for bit (numba).

* ``fma(a, b, c)``: a b + c with one rounding (LLVM's llvm.fma.f64; in software where a CPU
  has no FMA instruction).  numpy's dot product of two 2-vectors is
  ``fma(a1, b1, a0 b0)`` on OpenBLAS's Haswell kernels (control/adaptive_rls.py).
* ``pow_(x, y)``: the C library's ``pow``, which Python's ``x ** y`` calls.  numba's own
  ``x ** 2`` is ``x * x`` and its ``x ** 0.5`` a square root: correctly rounded, but not
  glibc's ``pow``, which differs from them in the last bit for about 0.1 % of arguments
  (measured: 1693 of 2 million squares, 880 of a million square roots).  The call goes
  through a symbol of its own, so LLVM does not recognise and rewrite it.
* ``round_sig(x, digits)``: ``float(f"{x:.{digits}g}")``, Python's correctly rounded
  decimal (ties to even), by exact error-free products (tests/test_exact.py compares it with
  Python on a million values and on every tie).
"""

from __future__ import annotations

import ctypes
import ctypes.util
import math

import llvmlite.binding as llvm
from llvmlite import ir
from numba import types
from numba.core import cgutils
from numba.extending import intrinsic

from nanopos_cli.physics.jit import njit

_LIBM = ctypes.CDLL(ctypes.util.find_library("m") or None)


def libm(name: str, arity: int):
    """An intrinsic calling the C library's function ``name`` of ``arity`` (1 or 2) float64
    arguments, through a symbol of its own (``nanopos_libm_NAME``): LLVM neither recognises
    nor rewrites the call, so compiled code gets the C library's numbers, as Python does."""
    symbol = f"nanopos_libm_{name}"
    llvm.add_symbol(symbol, ctypes.cast(getattr(_LIBM, name), ctypes.c_void_p).value)

    def typed(sig):
        def codegen(context, builder, signature, values):
            d = ir.DoubleType()
            f = cgutils.get_or_insert_function(builder.module,
                                               ir.FunctionType(d, [d] * arity), symbol)
            return builder.call(f, values)
        return sig, codegen
    f64 = types.float64
    if arity == 1:
        def call(typingctx, x):
            return typed(f64(f64))
    else:
        def call(typingctx, x, y):
            return typed(f64(f64, f64))
    call.__name__ = call.__qualname__ = f"libm_{name}"
    return intrinsic(call)


@intrinsic
def fma(typingctx, a, b, c):
    """a b + c with one rounding, for float64 a, b, c."""
    sig = types.float64(types.float64, types.float64, types.float64)

    def codegen(context, builder, signature, args):
        d = ir.DoubleType()
        f = cgutils.get_or_insert_function(builder.module, ir.FunctionType(d, [d, d, d]),
                                           "llvm.fma.f64")
        return builder.call(f, args)
    return sig, codegen


pow_ = libm("pow", 2)          # Python's x ** y
log1p_ = libm("log1p", 1)      # numpy's npy_log1p, math.log1p
exp_ = libm("exp", 1)


@njit(cache=True, refcounts=False)
def _above_half(hi, lo):
    """Rounding of the exact value hi + lo (lo at most half an ulp of hi, hi below 2^52):
    +1 above the midpoint between floor(hi) and the next integer, -1 below, 0 on it."""
    d = (hi - math.floor(hi)) - 0.5          # exact: a multiple of hi's ulp
    if d != 0.0:
        return 1 if d > 0 else -1
    return 1 if lo > 0 else (-1 if lo < 0 else 0)


@njit(cache=True, refcounts=False)
def _scaled(x, k):
    """x 10^k as an exact pair (hi, lo) with hi + lo = x 10^k, |k| <= 22."""
    if k >= 0:
        s = 10.0 ** k                         # exact up to 10^22
        hi = x * s
        return hi, fma(x, s, -hi)
    s = 10.0 ** (-k)
    hi = x / s
    rem = fma(-hi, s, x)                      # exact: x - hi s
    return hi, rem / s                        # only its sign matters (_above_half)


@njit(cache=True, refcounts=False)
def round_sig(x, digits):
    """float(f"{x:.{digits}g}") for finite x with 1 <= digits <= 15 and a decimal exponent
    within +-(22 - digits)."""
    if x == 0.0 or not math.isfinite(x):
        return x
    if x < 0:
        return -round_sig(-x, digits)
    e = int(math.floor(math.log10(x)))
    # the exact exponent: 10^e <= x < 10^(e+1)
    hi, lo = _scaled(x, -e)
    if hi < 1.0 or (hi == 1.0 and lo < 0):
        e -= 1
    elif hi > 10.0 or (hi == 10.0 and lo >= 0):
        e += 1
    k = digits - 1 - e
    hi, lo = _scaled(x, k)
    r = math.floor(hi)
    side = _above_half(hi, lo)
    if side > 0 or (side == 0 and r % 2 == 1):
        r += 1
    return r * 10.0 ** (-k) if k <= 0 else r / 10.0 ** k
