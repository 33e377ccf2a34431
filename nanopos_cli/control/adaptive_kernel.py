"""The adaptive pulse-width law of control/adaptive.py compiled (numba), on one state array: the
law's only implementation (``AdaptivePulseWidth`` calls it from Python, the simulator's
compiled positioning run, procedures/position_kernel.py, from its loop).

The state: the law's settings and scalars (G_*), then per model key (+1, -1, shared, +2, -2:
SLOT_OF) theta = [ln b', p], P (2 x 2, row-major), whether the key exists and whether a pulse
has used it.  The arithmetic is Python's: libm's pow for ``t ** 2`` (physics/exact.py) and
the fused dot products of control/adaptive_rls.py.
"""

from __future__ import annotations

import math

from nanopos_cli.control.adaptive_rls import rls_step
from nanopos_cli.physics.exact import pow_
from nanopos_cli.physics.jit import njit

(G_AMP, G_AMP0, G_LAST_DIR, G_B0, G_MIN_W, G_MAX_W, G_B_FLOOR, G_LAM, G_DEAD, G_PER_DIR,
 G_AFTER_REV, G_ADAPT, G_PRIOR_VAR, G_T_REF, G_P_LO, G_P_HI) = range(16)
SLOTS = 16                    # the first key's slot
SLOT_SIZE = 8                 # theta (2), P (4), exists, used
TH, PP, EXISTS, USED = 0, 2, 6, 7
KEYS = (1.0, -1.0, 2.0, -2.0, 0.0)          # slot j holds key KEYS[j]
STATE_SIZE = SLOTS + SLOT_SIZE * len(KEYS)
# update's record: width, moved, expected, b before, p before, b after, p after, adapted
RECORD_SIZE = 8


@njit(cache=True, refcounts=False, inline="always")
def slot(key):
    """The state offset of a model key."""
    j = 4 if key == 0.0 else (0 if key == 1.0 else (1 if key == -1.0 else
                                                   (2 if key == 2.0 else 3)))
    return SLOTS + SLOT_SIZE * j


@njit(cache=True, refcounts=False)
def key_of(A, direction):
    """The key the next pulse in ``direction`` uses (AdaptivePulseWidth._key)."""
    if A[G_PER_DIR] == 0:
        return 0.0
    if A[G_AFTER_REV] != 0 and A[G_LAST_DIR] * direction < 0:
        return 2.0 * direction
    return direction


@njit(cache=True, refcounts=False)
def b_of(A, key, t):
    """b of X = b t^2 that the key's model implies at width t."""
    s = slot(key)
    lnb, p = A[s + TH], A[s + TH + 1]
    return math.exp(lnb + p * math.log(t / A[G_T_REF])) / pow_(t, 2.0)


@njit(cache=True, refcounts=False)
def reset_key(A, key, lnb):
    """A key's model from its prior: theta = [lnb, 2], P = diag(9, prior variance)."""
    s = slot(key)
    A[s + TH], A[s + TH + 1] = lnb, 2.0
    A[s + PP], A[s + PP + 1], A[s + PP + 2], A[s + PP + 3] = 9.0, 0.0, 0.0, A[G_PRIOR_VAR]


@njit(cache=True, refcounts=False)
def _copy_key(A, to, frm):
    s, f = slot(to), slot(frm)
    for i in range(6):
        A[s + i] = A[f + i]


@njit(cache=True, refcounts=False)
def command(A, error_m):
    """The next pulse: (direction, width, signed force); a key's first pulse starts from its
    nearest used relative (the same direction's other key, then the other direction's of
    the same kind, then its other one)."""
    d = 1.0 if error_m >= 0 else -1.0
    k = key_of(A, d)
    s = slot(k)
    if A[G_PER_DIR] != 0 and A[s + USED] == 0:
        any_used = False
        for j in range(len(KEYS)):
            any_used = any_used or A[SLOTS + SLOT_SIZE * j + USED] != 0
        if any_used:
            if A[G_AFTER_REV] == 0:
                _copy_key(A, k, -k)
            else:
                twin = math.copysign(3.0 - abs(k), k)
                for other in (twin, -k, -twin):
                    if A[slot(other) + USED] != 0:
                        _copy_key(A, k, other)
                        break
    A[s + USED] = 1.0
    lnb, p = A[s + TH], A[s + TH + 1]
    w = A[G_T_REF] * math.exp((math.log(abs(error_m)) - lnb) / p)
    w = min(max(w, A[G_MIN_W]), A[G_MAX_W])
    return d, w, d * A[G_AMP]


@njit(cache=True, refcounts=False)
def update(A, direction, width_s, displacement_m, rec):
    """Feed a pulse's measured displacement (AdaptivePulseWidth.update); ``rec`` gets its
    record (RECORD_SIZE values).  Returns True when the model was adapted."""
    k = key_of(A, direction)
    s = slot(k)
    moved = displacement_m * direction
    expected = b_of(A, k, width_s) * pow_(width_s, 2.0)
    rec[0], rec[1], rec[2] = width_s, moved, expected
    rec[3], rec[4] = b_of(A, k, width_s), A[s + TH + 1]
    adapted = False
    sprang_back = moved < 0.25 * expected
    if A[G_ADAPT] != 0 and (abs(moved) > A[G_DEAD] or sprang_back):
        y = math.log(max(moved, 0.25 * expected))
        phi1 = math.log(width_s / A[G_T_REF])
        floor = math.log(max(A[G_B_FLOOR], 1e-300) * pow_(A[G_T_REF], 2.0))
        (A[s + TH], A[s + TH + 1], A[s + PP], A[s + PP + 1], A[s + PP + 2],
         A[s + PP + 3]) = rls_step(A[s + TH], A[s + TH + 1], A[s + PP], A[s + PP + 1],
                                   A[s + PP + 2], A[s + PP + 3], phi1, y, A[G_LAM],
                                   9.0 * 4, A[G_PRIOR_VAR] * 4, A[G_P_LO], A[G_P_HI], floor)
        adapted = True
    rec[5], rec[6], rec[7] = b_of(A, k, width_s), A[s + TH + 1], 1.0 if adapted else 0.0
    A[G_LAST_DIR] = direction
    return adapted


@njit(cache=True, refcounts=False)
def escalate(A, factor, coulomb_N, max_amplitude_N):
    """AdaptivePulseWidth.escalate: the amplitude raised by ``factor`` (at most
    ``max_amplitude_N``), every model from the preset b scaled as eq. (2); False at the
    maximum."""
    amp = A[G_AMP]
    new = min(amp * factor, max_amplitude_N)
    if new <= amp * (1 + 1e-9):
        return False
    a0 = A[G_AMP0]
    b_new = A[G_B0] * new * max(new - coulomb_N, 1e-12) / (a0 * max(a0 - coulomb_N, 1e-12))
    lnb = math.log(b_new * pow_(A[G_T_REF], 2.0))
    for j in range(len(KEYS)):
        if A[SLOTS + SLOT_SIZE * j + EXISTS] != 0:
            reset_key(A, KEYS[j], lnb)
    A[G_AMP] = new
    return True


@njit(cache=True, refcounts=False)
def at_floor(A, direction, width_s):
    """b is held at its floor: the pulses have stopped moving the stage."""
    t = width_s if width_s != 0 else A[G_T_REF]
    return b_of(A, key_of(A, direction), t) <= 1.05 * max(A[G_B_FLOOR], 1e-300)
