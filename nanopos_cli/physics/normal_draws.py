"""numpy's normal draws compiled (numba): the same numbers, three times faster.

The simulated sensor draws its noise from a numpy Generator (PCG64): about 5 000 values per
positioning run on the paper stage, 12 ns each on this machine, a fifth of a compiled run's
time (issue 15).  This is numpy's own algorithm (numpy/random/src/distributions/
distributions.c ``random_standard_normal``, BSD-3-Clause): PCG64's 128-bit step and XSL-RR
output, then the 256-layer ziggurat with numpy's tables (physics/ziggurat_tables.py, read
from numpy by docs/ziggurat_tables.py), its tail and wedges through libm's ``log1p`` and
``exp`` as numpy calls them.  It runs on the Generator's own state (read, advanced, written
back), so numpy's later draws go on where these end.

Before its first use in a process it draws 100 000 values from a fixed state both ways; where
any differs (another numpy, another algorithm) it is not used and numpy draws (``usable``).
tests/test_normal_draws.py compares 2 million values, tails included.
"""

from __future__ import annotations

import ctypes
import ctypes.util

import llvmlite.binding as llvm
import numpy as np
from llvmlite import ir
from numba import types
from numba.core import cgutils
from numba.extending import intrinsic

from nanopos_cli.physics import ziggurat_tables as tables
from nanopos_cli.physics.jit import njit

KI = np.array(tables.KI, dtype=np.uint64)
WI = np.array(tables.WI)
FI = np.array(tables.FI)
NOR_R = 3.6541528853610087963519472518         # numpy's ziggurat_nor_r
NOR_INV_R = 0.27366123732975827203338247596     # and ziggurat_nor_inv_r
MULT_HI, MULT_LO = 2549297995355413924, 4865540595714422341   # PCG's 128-bit multiplier
_MASK = (1 << 64) - 1

_LIBM = ctypes.CDLL(ctypes.util.find_library("m") or None)
for _name in ("log1p", "exp"):
    llvm.add_symbol(f"nanopos_libm_{_name}", ctypes.cast(getattr(_LIBM, _name),
                                                         ctypes.c_void_p).value)


def _libm(name):
    @intrinsic
    def call(typingctx, x):
        sig = types.float64(types.float64)

        def codegen(context, builder, signature, args):
            d = ir.DoubleType()
            f = cgutils.get_or_insert_function(builder.module, ir.FunctionType(d, [d]),
                                               f"nanopos_libm_{name}")
            return builder.call(f, args)
        return sig, codegen
    return call


log1p_, exp_ = _libm("log1p"), _libm("exp")


@intrinsic
def _pcg_step(typingctx, s_hi, s_lo, i_hi, i_lo, m_hi, m_lo):
    """(state m + inc) mod 2^128 on (high, low) uint64 halves."""
    u = types.uint64
    sig = types.UniTuple(u, 2)(u, u, u, u, u, u)

    def codegen(context, builder, signature, args):
        w, h = ir.IntType(128), ir.IntType(64)

        def join(hi, lo):
            return builder.or_(builder.shl(builder.zext(hi, w), ir.Constant(w, 64)),
                               builder.zext(lo, w))
        n = builder.add(builder.mul(join(args[0], args[1]), join(args[4], args[5])),
                        join(args[2], args[3]))
        return context.make_tuple(builder, signature.return_type,
                                  [builder.trunc(builder.lshr(n, ir.Constant(w, 64)), h),
                                   builder.trunc(n, h)])
    return sig, codegen


@njit(cache=True, refcounts=False, inline="always")
def _next64(st):
    """PCG64's next output: the state stepped, then XSL-RR of the new state."""
    hi, lo = _pcg_step(st[0], st[1], st[2], st[3], np.uint64(MULT_HI), np.uint64(MULT_LO))
    st[0], st[1] = hi, lo
    x = hi ^ lo
    rot = hi >> np.uint64(58)
    return (x >> rot) | (x << ((np.uint64(64) - rot) & np.uint64(63)))


@njit(cache=True, refcounts=False, inline="always")
def _next_double(st):
    return float(_next64(st) >> np.uint64(11)) * (1.0 / 9007199254740992.0)


@njit(cache=True, refcounts=False)
def fill(st, out, scale, ki, wi, fi):
    """out[j] = scale z_j for the next standard normals z of the PCG64 state ``st`` (state
    and increment as high and low uint64 halves; advanced)."""
    for j in range(out.size):
        while True:
            r = _next64(st)
            idx = np.int64(r & np.uint64(0xff))
            r = r >> np.uint64(8)
            rabs = (r >> np.uint64(1)) & np.uint64(0x000fffffffffffff)
            x = float(rabs) * wi[idx]
            if r & np.uint64(1):
                x = -x
            if rabs < ki[idx]:
                break                                    # 99.3 % of the draws
            if idx == 0:                                 # the tail
                while True:
                    xx = -NOR_INV_R * log1p_(-_next_double(st))
                    yy = -log1p_(-_next_double(st))
                    if yy + yy > xx * xx:
                        x = -(NOR_R + xx) if (rabs >> np.uint64(8)) & np.uint64(1) else \
                            NOR_R + xx
                        break
                break
            if (fi[idx - 1] - fi[idx]) * _next_double(st) + fi[idx] < exp_(-0.5 * x * x):
                break                                    # a wedge's point under the curve
        out[j] = x * scale


def draw(rng: np.random.Generator, out: np.ndarray, scale: float) -> None:
    """``out[:] = scale * rng.standard_normal(out.size)``, compiled where ``usable``."""
    if not usable():
        rng.standard_normal(out=out)
        out *= scale
        return
    bg = rng.bit_generator
    state = bg.state
    if state["bit_generator"] != "PCG64":
        rng.standard_normal(out=out)
        out *= scale
        return
    s = state["state"]
    st = np.array([s["state"] >> 64, s["state"] & _MASK, s["inc"] >> 64, s["inc"] & _MASK],
                  dtype=np.uint64)
    fill(st, out, scale, KI, WI, FI)
    s["state"] = (int(st[0]) << 64) | int(st[1])
    bg.state = state


_USABLE: list = []


def usable() -> bool:
    """The compiled draws are numpy's here (checked once per process on 100 000 values)."""
    if not _USABLE:
        ok = False
        try:
            rng = np.random.default_rng([7, 0x5E45])
            if rng.bit_generator.state["bit_generator"] == "PCG64":
                ref = rng.standard_normal(100_000) * 3e-9
                rng2 = np.random.default_rng([7, 0x5E45])
                ours = np.empty(100_000)
                _USABLE.append(True)                     # draw() may run while checking
                draw(rng2, ours, 3e-9)
                _USABLE.clear()
                ok = np.array_equal(ours, ref) and \
                    rng2.bit_generator.state == rng.bit_generator.state
        except Exception:                               # noqa: BLE001 - any failure: numpy
            _USABLE.clear()
            ok = False
        _USABLE.append(ok)
    return _USABLE[0]
