"""`nanopos check-device`: the conformance suite of docs/protocol.md, run against a device.

Each check exercises one part of the page at the protocol level (raw frames where the check is
about frames) and gives a verdict with the section of the page it tests.  Every move is small
and within the stage profile's limits: pulses of the profile's own pulse amplitude and
shortest widths, a hold of a few per cent of the voltage limit, a short track over at most
20 um; every check ends with a confirmed ``stop``.  Checks that need an operation to take
time (BUSY, the watchdog) are skipped on a device whose operations end at once (an emulator at
infinite speed).
"""

from __future__ import annotations

import math
import os
import time
from dataclasses import asdict, dataclass

import numpy as np

from nanopos_cli.backends import readings
from nanopos_cli.backends.link import Link, checked
from nanopos_cli.backends.protocol import Request, lrc, number, parse_reply
from nanopos_cli.config.profile import StageProfile
from nanopos_cli.errors import BackendError, NanoposError
from nanopos_cli.physics.excitation import emps_reference
from nanopos_cli.procedures.conformance_rest import check_between, check_rest
from nanopos_cli.procedures.device_session import (
    DRIVE_OFF_A,
    Failed,
    Session,
    Skip,
    elec,
    moves_of,
    raw_line,
    restore_limits,
    show,
    wait_idle,
)

PAGE = "docs/protocol.md"
CAPTURE = ("time_s", "position_m", "force_N", "current_A", "voltage_V")


@dataclass
class Check:
    name: str
    section: str
    passed: bool
    detail: str
    skipped: bool = False


def plan(profile: StageProfile) -> dict:
    """What the suite will do (``--dry-run``): the checks, and every move it makes."""
    m = moves_of(profile)
    return {"checks": [{"name": n, "section": s, "does": d} for n, s, d, _f in CHECKS],
            "moves": asdict(m)}


# ---- the checks ---------------------------------------------------------------------
def check_identity(s: Session) -> str:
    rep = checked(s.ask("id"), "id")
    missing = [k for k in ("name", "version", "protocol") if k not in rep.values]
    if missing:
        raise Failed(f"id lacks {', '.join(missing)}")
    if rep.get("protocol") != "1":
        raise Failed(f"protocol={rep.get('protocol')}: this host speaks 1")
    return f"{rep.get('name')} {rep.get('version')}, protocol 1"


def check_framing(s: Session) -> str:
    rid = s.link._next_id()
    s.link._buf, s.link._lines = b"", []
    s.link._write(Request(rid, "ping", ()).encode())
    raw = raw_line(s, 1.0)
    if raw is None:
        raise Failed("no reply to ping")
    if not raw.endswith(b"\r\n"):
        raise Failed(f"a reply ends in {raw[-2:]!r}, not CRLF")
    try:
        rep = parse_reply(raw.rstrip(b"\r\n"))
    except NanoposError as exc:
        raise Failed(f"the reply to ping does not parse: {exc}") from None
    if rep.id != rid:
        raise Failed(f"the reply carries id {rep.id}, the request {rid}")
    before = s.ask("result")
    body = f"{s.link._next_id():02d} pulse {number(s.m.force_N)} {number(s.m.width_s)} 0 0 0"
    bad = f"/{body}:{(int(lrc(body), 16) + 1) % 256:02X}\n".encode()
    rep = s.raw(bad, rid=-1)
    if rep is None or rep.ok or rep.rejection != "BADCRC" or rep.id is not None:
        raise Failed(f"a bad checksum was answered {show(rep)}, not @-- RJ BADCRC")
    after = s.ask("result")
    if after.data != before.data:
        raise Failed("a request with a bad checksum was executed")
    return "CRLF replies, ids echoed, a bad checksum refused and not executed"


def check_errors(s: Session) -> str:
    for args, word in ((("frobnicate",), "BADCOMMAND"), (("pos", "x"), "BADDATA"),
                       (("pulse", "1"), "BADDATA")):
        rep = s.ask(*args)
        if rep.ok or rep.rejection != word:
            raise Failed(f"{' '.join(args)!r} answered {show(rep)}, not RJ {word}")
    return "BADCOMMAND and BADDATA as the page says"


def check_reply_cache(s: Session) -> str:
    rid = s.link._next_id()
    frame = Request(rid, "pulse", (number(s.m.force_N), number(s.m.width_s), "0", "0",
                                   "0")).encode()
    first = s.raw(frame)
    if first is None or not first.ok:
        raise Failed(f"the pulse was answered {show(first)}")
    wait_idle(s)
    r1 = checked(s.ask("result"), "result")
    again = s.raw(frame)                      # the same id: a host's retry
    if again is None or again.encode() != first.encode():
        raise Failed(f"a repeated id was answered {show(again)}, not the first reply again")
    wait_idle(s)
    r2 = checked(s.ask("result"), "result")
    if r2.data != r1.data:
        raise Failed("a repeated id executed the pulse again")
    s.cached = (rid, frame)
    return "a request repeated with its id answered from the cache, not executed again"


def check_sessions(s: Session) -> str:
    rid, _frame = getattr(s, "cached", (None, None))
    if rid is None:
        raise Skip("needs the reply cache check first")
    checked(s.ask("open", os.urandom(4).hex()), "open")
    rep = s.raw(Request(rid, "now", ()).encode())
    if rep is None or "t" not in rep.values:
        raise Failed(f"after a new open, id {rid:02d} was answered {show(rep)} (the "
                     f"previous session's reply), not the new request")
    return "a new session's ids are its own"


def check_flags(s: Session) -> str:
    checked(s.ask("clear"), "clear")
    rep = s.ask("ping")
    if rep.flags:
        raise Failed(f"flags {''.join(rep.flags)} after clear")
    return "clear leaves no flag"


def check_limits(s: Session) -> str:
    m = s.m
    before = s.ask("result")
    narrow = (*m.limits[:4], min(m.limits[4], m.width_s / 2), m.width_s / 2 * 1.5)
    checked(s.ask("limits", *(number(v) for v in narrow)), "limits")
    try:
        rep = s.ask("pulse", number(m.force_N), number(m.width_s), "0", "0", "0")
        if rep.ok:
            wait_idle(s)
            raise Failed("a pulse wider than the soft width limit was accepted")
        if rep.rejection != "LIMIT":
            raise Failed(f"a pulse beyond the limits was answered {show(rep)}, not RJ LIMIT")
        if s.ask("result").data != before.data:
            raise Failed("a refused pulse left a result")
    finally:
        restore_limits(s)
    return "a pulse beyond the soft limits refused with LIMIT, nothing done"


def check_busy(s: Session) -> str:
    rep = s.ask("holdf", number(0.0), number(2.0), number(0.05))
    if not rep.busy:
        wait_idle(s)
        raise Skip("the device's operations end at once")
    try:
        other = s.ask("pulse", number(s.m.force_N), number(s.m.width_s), "0", "0", "0")
        query = s.ask("pos", "1")
        if other.ok or other.rejection != "BUSY":
            raise Failed(f"an operation during another was answered {show(other)}")
        if not query.ok:
            raise Failed(f"pos during an operation was answered {show(query)}")
    finally:
        s.stop()
    return "BUSY to an operation while one runs, queries answered"


def check_watchdog(s: Session) -> str:
    checked(s.ask("watchdog", number(0.3)), "watchdog")
    try:
        rep = s.ask("holdf", number(0.0), number(3.0), number(0.05))
        if not rep.busy:
            wait_idle(s)
            raise Skip("the device's operations end at once")
        time.sleep(0.9)                        # silent: the watchdog must act
        rep = s.ask("status")
        if rep.busy or rep.get("reason") != "aborted" or "FW" not in rep.flags:
            raise Failed(f"after 0.9 s of silence with a 0.3 s watchdog: {show(rep)}")
    finally:
        s.stop()
        checked(s.ask("watchdog", number(2.0)), "watchdog")
    return "a silent host's operation aborted with FW"


def check_stop(s: Session) -> str:
    s.op("holdf", 0.3 * s.m.force_N, 0.05, 0.01)
    rep = s.stop()
    if rep.number("force") != 0.0 or rep.get("rested") not in ("0", "1") or \
            not math.isfinite(rep.number("x")):
        raise Failed(f"stop answered {show(rep)}")
    i, _v = elec(s)
    if abs(i) > DRIVE_OFF_A:
        raise Failed(f"after stop the motor current is {i:.3g} A")
    return "a confirmed stop: force 0, no motor current"


def check_time_base(s: Session) -> str:
    t_a = s.now()
    res = s.pulse(settled=True)
    t_b = s.now()
    t = s.capture(int(res.number("rows"))).get("time_s")
    problem = readings.time_base_problem(t, t_a, t_b)
    if problem:
        raise Failed(problem)
    return f"capture times on the now clock ({len(t)} rows within {t_a:.6g}..{t_b:.6g} s)"


def check_capture(s: Session) -> str:
    dt, dur = 0.01, 0.1
    res = s.op("holdf", 0.0, dur, dt)
    cap = s.capture(int(res.number("rows")))
    missing = [c for c in CAPTURE if c not in cap]
    if missing:
        raise Failed(f"the capture lacks {', '.join(missing)}")
    steps = np.diff(cap["time_s"])
    if len(steps) < 5 or np.max(np.abs(steps - dt)) > 1e-6 * dt + 1e-12:
        raise Failed(f"a hold every {dt:g} s captured at steps {np.unique(steps.round(9))}")
    s.stop()
    return f"{len(cap['time_s'])} rows of the five columns every {dt:g} s"


def check_capture_rates(s: Session) -> str:
    """pulse: every 5 ms during the pulse, every 0.2 s while settling; pmove: every 10 ms."""
    w = max(s.m.width_s, 0.02)
    res = s.op("pulse", s.m.force_N, w, 0.2, 4 * s.m.step_m, 5.0)
    t = s.capture(int(res.number("rows"))).get("time_s")
    if t is None or len(t) < 4:
        raise Failed("a pulse with its settling captured fewer than 4 rows")
    t0 = t[0] - 5e-3                    # the pulse's start (the time base has its own check)
    during, after = t[t <= t0 + w + 1e-9], t[t > t0 + w + 1e-9]
    if len(during) < 2 or np.max(np.abs(np.diff(during) - 5e-3)) > 1e-6:
        raise Failed(f"during a {w * 1e3:g} ms pulse the capture steps are "
                     f"{np.unique(np.diff(during).round(6))} s, not 5 ms")
    if len(after) > 2 and np.max(np.abs(np.diff(after)[:-1] - 0.2)) > 1e-6:
        raise Failed(f"while settling the capture steps are {np.unique(np.diff(after).round(6))}"
                     f" s, not 0.2 s")
    x = checked(s.ask("pos", "20"), "pos").number("x")
    res = s.op("pmove", x, 10 * s.m.kp_per_s * s.m.kv_N_s_per_m, 0.6 * s.m.max_force_N, 0.1,
               4 * s.m.step_m, 2.0, 1000.0)
    t = s.capture(int(res.number("rows"))).get("time_s")
    s.stop()
    if t is None or len(t) < 2 or np.max(np.abs(np.diff(t) - 0.01)) > 1e-6:
        raise Failed("a pmove's capture is not every 10 ms")
    return "pulse every 5 ms, then every 0.2 s settling; pmove every 10 ms"


def check_drive_state(s: Session) -> str:
    v_hold = s.m.voltage_V
    s.op("holdv", v_hold, 0.05, 0.01)
    problem = readings.held_voltage_problem(v_hold, elec(s)[1])
    if problem:
        s.stop()
        raise Failed(problem)
    s.pulse()
    i, _v = elec(s)
    s.stop()
    if abs(i) > DRIVE_OFF_A:                   # (the voltage is the back-EMF of any motion)
        raise Failed(f"after a pulse the motor current is {i:.3g} A: the drive is not off")
    return "a hold's drive stays on after it; a pulse leaves the drive off"


def check_track(s: Session) -> str:
    m = s.m
    x0 = checked(s.ask("pos", "20"), "pos").number("x")
    lo, hi = m.travel
    start = min(max(x0, lo + 0.1 * (hi - lo)), hi - m.span_m - 0.1 * (hi - lo))
    dwell, rate = 0.2, 1000.0
    if abs(start - x0) > 0.5 * m.span_m:
        s.op("pmove", start, 10 * m.kp_per_s * m.kv_N_s_per_m, 0.6 * m.max_force_N, 0.2,
             4 * m.step_m, 20.0, 1000.0)
    ref = start + emps_reference(rate, m.span_m, (m.speed_m_per_s,), m.accel_m_per_s2, dwell,
                                 1, 0.0)
    res = s.op("track", rate, m.kp_per_s, m.kv_N_s_per_m, m.max_force_N, start, m.span_m,
               m.accel_m_per_s2, dwell, 1, 0.0, m.speed_m_per_s)
    cap = s.capture(int(res.number("rows")))
    s.stop()
    x = cap.get("position_m")
    if x is None or len(x) != len(ref):
        raise Failed(f"{0 if x is None else len(x)} capture rows, the reference has "
                     f"{len(ref)} samples")
    if "ref_m" in cap:
        problem = readings.track_reference_problem(cap["ref_m"], ref)
        if problem:
            raise Failed(problem)
    err = float(np.sqrt(np.mean((x - ref) ** 2)))
    if err > 0.1 * m.span_m:
        raise Failed(f"the motion follows the page's reference to {err:.3g} m rms over a "
                     f"{m.span_m:.3g} m span: not the page's reference")
    return f"the page's reference followed to {err:.3g} m rms over {m.span_m:.3g} m"


CHECKS = [
    ("identity", "Identity and version", "id: name, version, protocol 1", check_identity),
    ("framing", "Framing", "ping; a pulse with a wrong checksum (must not run)",
     check_framing),
    ("errors", "Replies and errors", "an unknown command, bad arguments", check_errors),
    ("reply-cache", "Sessions and the reply cache", "one pulse, its id sent twice",
     check_reply_cache),
    ("sessions", "Sessions and the reply cache", "open anew, reuse an id", check_sessions),
    ("flags", "Flags", "clear", check_flags),
    ("limits", "Limits", "narrow the width limit; a pulse beyond it (must not run)",
     check_limits),
    ("busy", "Operations", "a 2 s hold with no force; requests during it", check_busy),
    ("watchdog", "Watchdog", "a 3 s hold with no force, the host silent", check_watchdog),
    ("stop", "Stop", "a hold at 0.3 of the pulse force, then stop", check_stop),
    ("time-base", "Capture", "a pulse between two reads of the clock", check_time_base),
    ("capture", "Capture", "a 0.1 s hold with no force, captured every 10 ms",
     check_capture),
    ("capture-rates", "Capture", "a 20 ms pulse with its settling; a pmove to where it is",
     check_capture_rates),
    ("drive-state", "Drive state", "a 50 ms hold at 5 % of the voltage limit, a pulse",
     check_drive_state),
    ("track", "Track", "a short track over at most 20 um", check_track),
    ("rest", "Rest", "settles of 0.4 and 1 s at rest, a 0.3 s pmove to where it rests; with "
     "rest_means, 4 settles at a tolerance of the block means' spread", check_rest),
    ("between", "Between operations", "a pulse that rests, then the host silent 0.6 s",
     check_between),
]


def run_checks(link: Link, profile: StageProfile, progress=lambda d: None) -> list[Check]:
    s = Session(link, moves_of(profile))
    for cmd, args in (("clear", ()), ("watchdog", (number(2.0),)),
                      ("limits", tuple(number(v) for v in s.m.limits))):
        checked(link.transact(cmd, *args), cmd)
    out = []
    for k, (name, section, _does, fn) in enumerate(CHECKS):
        try:
            detail, passed, skipped = fn(s), True, False
        except Skip as exc:
            detail, passed, skipped = f"skipped: {exc}", True, True
        except (Failed, NanoposError) as exc:
            detail, passed, skipped = str(exc), False, False
            try:
                s.stop()
            except BackendError:
                pass
        out.append(Check(name, f"{PAGE}#{_anchor(section)}", passed, detail, skipped))
        progress({"done": k + 1, "total": len(CHECKS)})
    return out



def _anchor(section: str) -> str:
    return "-".join(section.lower().split())
