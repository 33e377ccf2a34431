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

import numpy as np
from llvmlite import ir
from numba import types
from numba.extending import intrinsic

from nanopos_cli.physics import ziggurat_tables as tables
from nanopos_cli.physics.exact import exp_, log1p_
from nanopos_cli.physics.jit import njit

KI = np.array(tables.KI, dtype=np.uint64)
WI = np.array(tables.WI)
FI = np.array(tables.FI)
NOR_R = 3.6541528853610087963519472518         # numpy's ziggurat_nor_r
NOR_INV_R = 0.27366123732975827203338247596     # and ziggurat_nor_inv_r
MULT_HI, MULT_LO = 2549297995355413924, 4865540595714422341   # PCG's 128-bit multiplier
_MASK = (1 << 64) - 1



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
def _next64(st, at):
    """PCG64's next output: the state stepped, then XSL-RR of the new state (st[at[0]],
    st[at[1]]: the state's high and low halves; st[at[2]], st[at[3]]: the increment's)."""
    hi, lo = _pcg_step(st[at[0]], st[at[1]], st[at[2]], st[at[3]], np.uint64(MULT_HI),
                       np.uint64(MULT_LO))
    st[at[0]], st[at[1]] = hi, lo
    x = hi ^ lo
    rot = hi >> np.uint64(58)
    return (x >> rot) | (x << ((np.uint64(64) - rot) & np.uint64(63)))


@njit(cache=True, refcounts=False, inline="always")
def _next_double(st, at):
    return float(_next64(st, at) >> np.uint64(11)) * (1.0 / 9007199254740992.0)


@njit(cache=True, refcounts=False)
def fill(st, at, out, scale, ki, wi, fi):
    """out[j] = scale z_j for the next standard normals z of the PCG64 state ``st`` (uint64
    halves, where ``at`` says; advanced)."""
    for j in range(out.size):
        while True:
            r = _next64(st, at)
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
                    xx = -NOR_INV_R * log1p_(-_next_double(st, at))
                    yy = -log1p_(-_next_double(st, at))
                    if yy + yy > xx * xx:
                        x = -(NOR_R + xx) if (rabs >> np.uint64(8)) & np.uint64(1) else \
                            NOR_R + xx
                        break
                break
            if (fi[idx - 1] - fi[idx]) * _next_double(st, at) + fi[idx] < exp_(-0.5 * x * x):
                break                                    # a wedge's point under the curve
        out[j] = x * scale


HI_LO = (0, 1, 2, 3)              # st = [state high, low, increment high, low]


class Stream:
    """A Generator's standard normals, compiled where ``usable``: on numpy's own PCG64 state
    in memory where its layout is known (two little-endian 128-bit integers, checked against
    the Generator's ``state`` when made), else through ``state`` (a dictionary each draw)."""

    def __init__(self, rng: np.random.Generator):
        self.rng = rng
        self.view, self.at = _state_view(rng)

    def draw(self, out: np.ndarray, scale: float) -> None:
        """``out[:] = scale * rng.standard_normal(out.size)``."""
        if self.view is not None and usable():
            fill(self.view, self.at, out, scale, KI, WI, FI)
        else:
            draw(self.rng, out, scale)


def _state_view(rng):
    """numpy's PCG64 state as 4 uint64 in its memory, and where its halves lie (or None)."""
    try:
        bg = rng.bit_generator
        s = bg.state
        if s["bit_generator"] != "PCG64":
            return None, None
        addr = ctypes.cast(bg.ctypes.state, ctypes.POINTER(ctypes.c_void_p))[0]
        view = np.ctypeslib.as_array((ctypes.c_uint64 * 4).from_address(addr))
        st, inc = s["state"]["state"], s["state"]["inc"]
        if [int(v) for v in view] == [st & _MASK, st >> 64, inc & _MASK, inc >> 64]:
            return view, np.array([1, 0, 3, 2], dtype=np.int64)
    except (AttributeError, KeyError, TypeError, ValueError):
        pass
    return None, None


def draw(rng: np.random.Generator, out: np.ndarray, scale: float) -> None:
    """``out[:] = scale * rng.standard_normal(out.size)``, compiled where ``usable`` (through
    the Generator's ``state``)."""
    bg = rng.bit_generator
    state = bg.state
    if state["bit_generator"] != "PCG64" or not usable():
        rng.standard_normal(out=out)
        out *= scale
        return
    s = state["state"]
    st = np.array([s["state"] >> 64, s["state"] & _MASK, s["inc"] >> 64, s["inc"] & _MASK],
                  dtype=np.uint64)
    fill(st, np.array(HI_LO, dtype=np.int64), out, scale, KI, WI, FI)
    s["state"] = (int(st[0]) << 64) | int(st[1])
    bg.state = state


_USABLE: list = []


def usable() -> bool:
    """The compiled draws are numpy's here: checked once per process on 100 000 values, both
    through the Generator's state and on its memory."""
    if not _USABLE:
        ok = False
        _USABLE.append(True)                   # the draws below run compiled
        try:
            ref = np.random.default_rng([7, 0x5E45])
            want = ref.standard_normal(100_000) * 3e-9
            ok = True
            for how in ("state", "memory"):
                rng = np.random.default_rng([7, 0x5E45])
                got = np.empty(100_000)
                if how == "state":
                    draw(rng, got, 3e-9)
                else:
                    stream = Stream(rng)
                    if stream.view is None:
                        continue
                    stream.draw(got, 3e-9)
                ok = ok and np.array_equal(got, want) and \
                    rng.bit_generator.state == ref.bit_generator.state
        except Exception:                      # noqa: BLE001 - any failure: numpy draws
            ok = False
        _USABLE.clear()
        _USABLE.append(ok)
    return _USABLE[0]
