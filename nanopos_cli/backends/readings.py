"""What the host checks of a device's reading of docs/protocol.md: one rule each, used by the
serial stage as it runs and by `nanopos check-device`.  Each returns the problem in words, or
None when the device reads the page as written."""

from __future__ import annotations

import numpy as np

HOLD_V_TOL = (0.02, 1e-3)    # a held voltage read back after the hold: relative, absolute (V)
TRACK_REF_TOL_M = 1e-12      # the device's track reference against the page's (rms)
BLOCK_S = 0.2                # a pulse's or settle's rest judges a block of readings this often
PULSE_ROW_S = 5e-3           # a pulse's capture: a row this often during the pulse
PMOVE_ROW_S = 0.01           # a pmove's capture: a row this often
IDLE_MOTION_STEPS = 5        # between operations: a stage at rest moves at most its tolerance
                             # and this many sensor steps (the two reads' noise)


def pulse_end_s(t_first_s: float, width_s: float) -> float:
    """When a pulse's force ended, from its capture's first row: PULSE_ROW_S in, or at the
    pulse's end if it is shorter (docs/protocol.md, Capture)."""
    return t_first_s - min(PULSE_ROW_S, width_s) + width_s


def time_base_problem(t, t_a: float, t_b: float) -> str | None:
    """Capture times ``t`` of an operation between two reads of ``now`` (t_a before the
    request, t_b after the end): on that clock, strictly increasing (Capture)."""
    if t is None or len(t) < 2:
        return "the operation captured fewer than 2 rows"
    eps = 1e-9 * max(1.0, abs(t_b))
    if t[0] < t_a - eps or t[-1] > t_b + eps:
        return (f"the device's capture times ({t[0]:.6g} to {t[-1]:.6g} s) are not on its "
                f"`now` clock ({t_a:.6g} before, {t_b:.6g} s after)")
    if np.any(np.diff(t) <= 0):
        return "capture times do not increase"
    return None


def held_voltage_problem(asked_V: float, read_V: float) -> str | None:
    """The voltage ``elec`` reads after a ``holdv`` of ``asked_V`` (Drive state)."""
    if abs(read_V - asked_V) <= HOLD_V_TOL[0] * abs(asked_V) + HOLD_V_TOL[1]:
        return None
    return (f"after holding {asked_V:.4g} V the device applies {read_V:.4g} V: it must keep a "
            f"hold's drive on until the next operation or stop")


def track_reference_problem(ref_device, ref_page) -> str | None:
    """The reference a ``track_ref`` device followed against the page's (Track)."""
    if len(ref_device) != len(ref_page):
        return (f"the device's track reference has {len(ref_device)} samples, the page's "
                f"{len(ref_page)}")
    off = float(np.sqrt(np.mean((np.asarray(ref_device) - ref_page) ** 2)))
    if off <= TRACK_REF_TOL_M:
        return None
    return f"the device's track reference differs from the page's by {off:.3g} m rms"


def rest_problem(t, rest_m, window_s: float, tol_m: float, earliest_s: float) -> str | None:
    """An operation the device ended at rest (Rest): not before the rule could first be judged
    (``earliest_s``: its first block, or a pmove's start, plus the window), and, with the block
    means it judged (``rest_m``, capability rest_means), their range over the last window at
    most the tolerance."""
    if window_s <= 0:
        return None
    eps = 1e-6
    if t[-1] < earliest_s - eps:
        return (f"the device called the stage at rest at {t[-1]:.6g} s, before its "
                f"{window_s:g} s window could be judged ({earliest_s:.6g} s)")
    if rest_m is None:
        return None
    spread = window_spread(t, rest_m, window_s, len(t) - 1)
    if spread is None:
        return "the device called the stage at rest with no block means over its window"
    if spread > tol_m * (1 + 1e-9) + 1e-15:
        return (f"the device called the stage at rest with block means {spread:.3g} m apart "
                f"over the last {window_s:g} s, more than the tolerance {tol_m:.3g} m")
    return None


def window_spread(t, rest_m, window_s: float, j: int) -> float | None:
    """The range of the block means the rest rule judges at row ``j``: from the last block at
    or before t_j - window through t_j (None: no block that early yet)."""
    ok = np.isfinite(rest_m[:j + 1])
    tb, mb = np.asarray(t[:j + 1])[ok], np.asarray(rest_m[:j + 1])[ok]
    if not len(tb):
        return None
    head = np.flatnonzero(tb <= tb[-1] - window_s + 1e-9)
    if not len(head):
        return None
    m = mb[head[-1]:]
    return float(m.max() - m.min())


def idle_motion_problem(rested, x0_m: float, resolution_m: float,
                        then: str = "began the next operation") -> str | None:
    """The next operation's start (or a stop's position) against where the last operation
    rested (Between operations): ``rested`` its (x1, tolerance), None when it did not rest."""
    if rested is None or not np.isfinite(x0_m):
        return None
    x1, tol = rested
    moved = abs(x0_m - x1)
    if moved <= tol + IDLE_MOTION_STEPS * resolution_m:
        return None
    return (f"the stage rested at {x1:.9g} m and {then} at {x0_m:.9g} m: it moved "
            f"{moved:.3g} m on its own")
