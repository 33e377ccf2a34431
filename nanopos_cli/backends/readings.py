"""What the host checks of a device's reading of docs/protocol.md: one rule each, used by the
serial stage as it runs and by `nanopos check-device`.  Each returns the problem in words, or
None when the device reads the page as written."""

from __future__ import annotations

import numpy as np

HOLD_V_TOL = (0.02, 1e-3)    # a held voltage read back after the hold: relative, absolute (V)
TRACK_REF_TOL_M = 1e-12      # the device's track reference against the page's (rms)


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
