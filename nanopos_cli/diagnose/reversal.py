"""Starts of motion: does the reading leave rest when the declared model says the stage does?

Wherever the reading stops (a rest, or a pause of at least ``min_hold_s`` at a turning point)
and then moves again, the drive has stopped too: the slide is pushed until then.  The declared
model, as fitted (M, F_v, F_c, offset), is started there (from the drive's state one sample
before the stop, from a quadratic through the last 10 ms of approach) and run under the
measured force: it breaks away when |F - offset| exceeds F_c and slides until its speed crosses
zero.  Its travel at the instant the reading leaves its hold (by more than 1.5 quanta, or six
standard deviations of the reading's noise) less what the reading shows is the motion the
reading did not show: the lost motion of that start.

``backlash``: the drive crosses a gap before the slide (and the sensor on it) follows, at every
reversal.  Its estimate is the mean lost motion over the reversals; it is checked held out
(each reversal predicted from the others: leave-one-out) and must lower that error by
``min_gain``, exceed three standard errors and five times the reading's start threshold.
Starts in the same direction as the last move are the control: their mean lost motion (what
the method reads without backlash) is subtracted.  RMS values in metres.

Stated assumption: the declared model breaks away at F_c (a stage whose static friction is well
above F_c shows a stiction delay as lost motion; starts in the same direction as the last move
then show it too, which the report gives beside the reversals).
"""

from __future__ import annotations

import math

import numpy as np


def _runs(mask):
    edges = np.flatnonzero(np.diff(np.concatenate([[0], mask.astype(int), [0]])))
    return list(zip(edges[::2], edges[1::2]))


def _quantum(q) -> float:
    d = np.abs(np.diff(q))
    d = d[d > 1e-15]
    return float(np.min(d)) if d.size else 0.0


def _model_travel(f, dt, M, fv, fc, off, v0):
    """Declared model from speed v0 under the force samples f (each acting over one sample
    interval, as a drive updates its output): its travel at the end."""
    x, v = 0.0, float(v0)
    moving = math.copysign(1.0, v) if v else 0.0
    for fk in f:
        drive = fk - off
        if moving == 0.0:
            if abs(drive) <= fc:
                continue
            moving = math.copysign(1.0, drive)
        a = (drive - fc * moving - fv * v) / M
        v_new = v + a * dt
        if v_new * moving <= 0.0:        # stops within the step (at the zero crossing)
            x += 0.5 * v * dt * (v / (v - v_new) if v != v_new else 1.0)
            v, moving = 0.0, 0.0
            continue
        x += 0.5 * (v + v_new) * dt
        v = v_new
    return x


def _holds(q, thr, min_len):
    """[r0, r1) runs where the reading stays within thr of q[r0], at least min_len long; r1 is
    the first sample that leaves."""
    out, r0, n = [], 0, len(q)
    while r0 < n - 1:
        r1 = r0 + 1
        while r1 < n and abs(q[r1] - q[r0]) <= thr:
            r1 += 1
        if r1 - r0 >= min_len and r1 < n:
            out.append((r0, r1))
        r0 = r1
    return out


def _rest_threshold(q) -> float:
    """How far the reading may wander and still be at rest: 1.5 quanta, or six standard
    deviations of its noise (the robust spread of its second difference, / sqrt 6 for white
    noise, which motion at these rates hardly touches)."""
    d2 = np.diff(q, 2)
    noise = float(np.median(np.abs(d2 - np.median(d2)))) * 1.4826 / math.sqrt(6)
    return max(1.5 * _quantum(q), 6 * noise, 1e-12)


def rest_holds(s, min_hold_s=0.005) -> tuple[list[tuple[int, int]], float]:
    """Every stretch the reading stays at rest for at least min_hold_s, as [r0, r1) rows of
    the record (r1 the first reading that leaves), and the threshold that decided it.  A
    diagnosis scans once and passes the result to every test that needs it."""
    t, q = s.t_full, s.q_raw_full
    dt = float(np.median(np.diff(t)))
    thr = _rest_threshold(q)
    return _holds(q, thr, max(2, int(round(min_hold_s / dt)))), thr


def starts_of_motion(s, base: dict, holds=None) -> tuple[list[dict], float]:
    """Every instant the reading stops (a rest, or a pause at a turning point) for at least
    min_hold_s and then moves again.  Where the reading stops, the drive stops too (the slide
    is pushed until then), so the declared model starts there at rest and is run under the
    measured force until the reading moves again; its travel is what the reading did not show.
    Without lost motion it is at most a quantum of the reading: the model breaks away when the
    reading does.  ``holds``: what ``rest_holds`` returns (scanned here when not given)."""
    t, q, f = s.t_full, s.q_raw_full, s.f_raw_full
    dt = float(np.median(np.diff(t)))
    runs, thr = holds if holds is not None else rest_holds(s)
    look = max(1, int(round(s.support_s / dt)))
    out = []
    fit_n = max(4, int(round(0.01 / dt)))          # 10 ms of approach
    for r0, r1 in runs:
        if r0 < look + fit_n:
            continue
        away = np.flatnonzero(np.abs(q[r0 - look:r0] - q[r0]) > 2 * thr)
        if not away.size:                  # not a stop after motion
            continue
        came_from = math.copysign(1.0, q[r0] - q[r0 - look + int(away[-1])])
        direction = math.copysign(1.0, q[r1] - q[r0])
        # the drive's state one sample before the reading stops: the slide still moves with it
        # there; position and speed from a quadratic through the last 10 ms of approach
        a = r0 - 1
        k = np.arange(a - fit_n + 1, a + 1)
        c = np.polyfit((k - a) * dt, q[k], 2)
        x_model = c[2] + _model_travel(f[a:r1], dt, base["mass_kg"], base["viscous_Ns_per_m"],
                                       base["coulomb_friction_N"], base["offset_N"], c[1])
        out.append({"time_s": float(t[r0]), "direction": direction,
                    "reversal": bool(came_from != direction),
                    "lost_motion_m": float(direction * (x_model - q[r1])),
                    "hold_s": float(t[r1] - t[r0])})
    return out, thr


def diagnose_reversals(s, base: dict, min_gain=0.05, holds=None) -> dict:
    starts, thr = starts_of_motion(s, base, holds)
    rev = np.array([x["lost_motion_m"] for x in starts if x["reversal"]])
    same = np.array([x["lost_motion_m"] for x in starts if not x["reversal"]])
    # starts in the same direction are the control: what the method reads without lost motion
    control = float(np.mean(same)) if same.size >= 2 else 0.0
    floor = 5 * thr                   # the reading must leave rest by thr before a start shows
    out = {"quantity": "position_m", "starts": len(starts), "reversals": int(rev.size),
           "lost_motion_reversal_m": rev.tolist(), "lost_motion_same_direction_m": same.tolist(),
           "control_m": control, "resolvable_m": floor, "effects": []}
    if rev.size < 3:
        out["note"] = "fewer than 3 reversals from rest: backlash not tested"
        return out
    y = rev - control
    before = float(np.sqrt(np.mean(y ** 2)))
    loo = np.array([y[i] - np.mean(np.delete(y, i)) for i in range(y.size)])
    after = float(np.sqrt(np.mean(loo ** 2)))
    gap = float(np.mean(y))
    se = float(np.std(y, ddof=1) / math.sqrt(y.size))
    out.update({"rms_before": before, "heldout_rms_before": before, "rms_after": before,
                "heldout_rms_after": before, "mean_lost_motion_m": gap,
                "mean_lost_motion_se_m": se})
    if after < (1 - min_gain) * before and gap > 3 * se and gap > floor:
        rms_after = float(np.sqrt(np.mean((y - gap) ** 2)))
        out["effects"].append({"name": "backlash", "quantity": "position_m",
                               "params": {"gap_m": gap}, "sd": {"gap_m": se},
                               "rms_after": rms_after, "heldout_rms_before": before,
                               "heldout_rms_after": after, "bic_change": None})
        out["rms_after"], out["heldout_rms_after"] = rms_after, after
    elif gap > 3 * se:
        out["note"] = (f"lost motion {gap * 1e9:.0f} nm at reversals is below what the reading "
                       f"resolves here ({floor * 1e9:.0f} nm): not reported")
    return out
