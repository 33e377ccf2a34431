"""`nanopos check-device`'s checks of rest and of what happens between operations
(docs/protocol.md, Rest and Between operations).

A stage at rest after a confirmed stop is asked to settle with two windows and a tolerance any
stage at rest meets: each must end at rest, not before its first block (0.2 s in) and its
window, and within a block and a margin after that; a pmove to where it rests, likewise after
its window.  With capability ``rest_means`` the
device's own block means are judged too: settles with a tolerance near the means' spread must
end at the first block where the rule of the page holds, or time out where it never held; a
device that reads the tolerance or the window another way ends where the rule does not hold.
"""

from __future__ import annotations

import time

import numpy as np

from nanopos_cli.backends import readings
from nanopos_cli.backends.link import checked
from nanopos_cli.procedures.device_session import DRIVE_OFF_A, Failed, Session, elec

WINDOWS_S = (0.4, 1.0)        # settle windows whose lengths the device must keep
END_MARGIN_S = 0.25           # a settle at rest ends within window + one block + this
TIGHT_TRIES = 4               # settles at a tolerance of about the block means' spread
TIGHT_TIMEOUT_S = 3.0
IDLE_S = 0.3                  # between operations: the host silent this long (wall)
PMOVE_WINDOW_S = 0.3          # a pmove's window; its rule is checked every 50 ms
PMOVE_CHECK_S = 0.05


def check_rest(s: Session) -> str:
    s.stop()
    wide = 20 * s.m.step_m
    for win in WINDOWS_S:
        res = s.op("settle", win, wide, 5.0)
        t = s.capture(int(res.number("rows"))).get("time_s")
        if res.get("reason") != "rested" or t is None or not len(t):
            raise Failed(f"a settle of a stage at rest (window {win:g} s, tolerance "
                         f"{wide:.3g} m) ended {res.get('reason')!r}, not at rest")
        # from the settle's start: its rows are its blocks, the first 0.2 s in (the time
        # base has a check of its own)
        took = float(t[-1] - t[0]) + readings.BLOCK_S
        lo = readings.BLOCK_S + win
        hi = lo + readings.BLOCK_S + END_MARGIN_S
        if not lo - 1e-6 <= took <= hi:
            raise Failed(f"a settle with a {win:g} s window called a stage at rest after "
                         f"{took:.3g} s, not within {lo:.3g}..{hi:.3g} s: not the request's "
                         f"window")
    said = f"settles of {' and '.join(f'{w:g}' for w in WINDOWS_S)} s"
    took = _pmove_in_place(s, PMOVE_WINDOW_S, wide)
    hi = PMOVE_WINDOW_S + PMOVE_CHECK_S + END_MARGIN_S
    if not PMOVE_WINDOW_S - 1e-6 <= took <= hi:
        raise Failed(f"a pmove to where the stage rests with a {PMOVE_WINDOW_S:g} s window "
                     f"ended at rest after {took:.3g} s, not within {PMOVE_WINDOW_S:g}..{hi:.3g} "
                     f"s: not the request's window")
    said += f" and a pmove of {PMOVE_WINDOW_S:g} s kept their windows"
    if "rest_means" not in s.link.caps:
        return said + "; the tolerance not judged (no rest_means)"
    tol, win = max(s.m.block_sd_m, 1e-12), WINDOWS_S[0]
    outcomes = []
    for _ in range(TIGHT_TRIES):
        res = s.op("settle", win, tol, TIGHT_TIMEOUT_S)
        cap = s.capture(int(res.number("rows")))
        t, means = cap.get("time_s"), cap.get("rest_m")
        if means is None or t is None or not len(t):
            raise Failed("a settle's capture has no rest_m, though the device has rest_means")
        first = first_rest(t, means, win, tol)
        reason = res.get("reason")
        if reason == "rested" and first != len(t) - 1:
            where = "where its block means are " + (
                "not within the tolerance" if first is None or first > len(t) - 1 else
                f"past the first block at rest ({t[first]:.6g} s)")
            raise Failed(f"a settle (window {win:g} s, tolerance {tol:.3g} m) ended at rest at "
                         f"{t[-1]:.6g} s, {where}")
        if reason == "timeout" and first is not None:
            raise Failed(f"a settle timed out though its block means were at rest at "
                         f"{t[first]:.6g} s")
        outcomes.append(reason)
    return (said + f"; {TIGHT_TRIES} settles at {tol:.3g} m judged on the device's means "
            f"({', '.join(outcomes)})")


def _pmove_in_place(s: Session, window_s: float, tol_m: float) -> float:
    """A pmove to where the stage rests: the seconds until it called the stage at rest (its
    capture's rows every 10 ms, the first 10 ms in).  Its gain puts a tenth of the pulse force
    on a sensor step, so the readings' noise never breaks the stage away."""
    x = checked(s.ask("pos", "20"), "pos").number("x")
    res = s.op("pmove", x, 0.1 * s.m.force_N / s.m.step_m, 0.6 * s.m.max_force_N,
               window_s, tol_m, 5.0, 1000.0)
    t = s.capture(int(res.number("rows"))).get("time_s")
    if res.get("reason") != "rested" or t is None or not len(t):
        raise Failed(f"a pmove to where the stage rests ended {res.get('reason')!r}, not at "
                     f"rest")
    return float(t[-1] - t[0]) + readings.PMOVE_ROW_S


def first_rest(t, means, window_s: float, tol_m: float) -> int | None:
    """The first row at which the page's rule holds on the captured block means."""
    for j in range(len(t)):
        if not np.isfinite(means[j]):
            continue
        spread = readings.window_spread(t, means, window_s, j)
        if spread is not None and spread <= tol_m * (1 + 1e-9) + 1e-15:
            return j
    return None


def check_between(s: Session) -> str:
    s.stop()
    res = s.pulse(settled=True)
    if res.get("reason") != "rested":
        raise Failed(f"the suite's pulse did not end at rest ({res.get('reason')!r})")
    x1 = res.number("x1")
    t_a = s.now()
    time.sleep(IDLE_S)
    x_a = checked(s.ask("pos", "20"), "pos").number("x")
    time.sleep(IDLE_S)
    x_b = checked(s.ask("pos", "20"), "pos").number("x")
    t_b = s.now()
    i, _v = elec(s)
    s.stop()
    bound = 4 * s.m.step_m + 6 * s.m.block_sd_m
    moved = max(abs(x_a - x1), abs(x_b - x1))
    if moved > bound:
        raise Failed(f"after a pulse that rested at {x1:.9g} m the stage read {x_a:.9g} and "
                     f"{x_b:.9g} m with the host silent: it moved {moved:.3g} m on its own")
    if abs(i) > DRIVE_OFF_A:
        raise Failed(f"between operations after a pulse the motor current is {i:.3g} A")
    if t_b < t_a:
        raise Failed(f"the clock went back between operations ({t_a:.6g} then {t_b:.6g} s)")
    return (f"no motion of its own over {2 * IDLE_S:g} s (within {moved:.3g} m), the drive "
            f"off, the clock on")
