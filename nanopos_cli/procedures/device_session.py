"""A session of `nanopos check-device` with a device: raw requests with chosen ids, the moves the
suite makes (from the stage profile, within its limits), and the helpers its checks share."""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np

from nanopos_cli.backends.link import Link, checked, read_capture
from nanopos_cli.backends.protocol import Reply, Request, number
from nanopos_cli.config.profile import StageProfile

POLL_S = 0.02
DRIVE_OFF_A = 1e-3            # the motor current of a drive that is off
OP_WAIT_S = 30.0              # the longest any operation of the suite may take (wall)


class Skip(Exception):
    """The device cannot show this behaviour here (e.g. its operations end at once)."""


class Failed(Exception):
    pass


@dataclass(frozen=True)
class Moves:
    """What the suite applies, from the profile (all within its limits)."""
    force_N: float
    width_s: float
    voltage_V: float
    span_m: float
    speed_m_per_s: float
    accel_m_per_s2: float
    kp_per_s: float
    kv_N_s_per_m: float
    max_force_N: float
    travel: tuple[float, float]
    step_m: float
    limits: tuple[float, ...]      # the profile's soft limits, as ``limits`` sends them
    block_sd_m: float = 0.0        # the spread of a block mean of 20 readings at rest


PULSE_FACTOR = 1.25                # pulses at 1.25 F_s, as `nanopos pulse` by default


def moves_of(profile: StageProfile) -> Moves:
    from nanopos_cli.config import derived
    from nanopos_cli.config.params import limits_of
    lim = limits_of(profile)
    force = min(PULSE_FACTOR * profile.friction.static, lim.max_force_N)
    width = max(lim.min_width_s, 5e-3)
    travel = (lim.travel_min_m, lim.travel_max_m)
    span = min(20e-6, 0.1 * (travel[1] - travel[0]))
    kp, kv = derived.track_gains(profile, 1000.0)
    speed = min(0.05 * derived.top_speed(profile), span / 0.2)
    return Moves(force, width, 0.05 * lim.max_voltage_V, span, speed,
                 0.25 * derived.max_acceleration(profile), kp, kv, lim.max_force_N, travel,
                 derived.sensor_step_m(profile),
                 (lim.travel_min_m, lim.travel_max_m, lim.max_force_N, lim.max_voltage_V,
                  lim.min_width_s, lim.max_width_s),
                 math.sqrt(profile.sensor.noise_rms ** 2
                           + (profile.sensor.resolution or 0.0) ** 2 / 12) / math.sqrt(20))


class Session:
    """Raw requests on a link: frames with chosen ids, replies read as they come."""

    def __init__(self, link: Link, moves: Moves):
        self.link, self.m = link, moves

    def ask(self, command: str, *args, rid: int | None = None) -> Reply:
        rep = self.raw(Request(self.link._next_id() if rid is None else rid, command,
                               tuple(str(a) for a in args)).encode())
        if rep is None:
            raise Failed(f"no reply to {command!r}")
        return rep

    def raw(self, frame: bytes, rid: int | None = None, timeout_s: float = 1.0
            ) -> Reply | None:
        """Write ``frame`` once and read the reply with its id (or with no id)."""
        if rid is None:
            rid = int(frame[1:3]) if frame[1:3].isdigit() else None
        self.link._buf, self.link._lines = b"", []
        self.link._write(frame)
        return self.link._read_reply(rid if rid is not None else -1,
                                     time.monotonic() + timeout_s)

    def op(self, command: str, *args) -> Reply:
        """An operation: accepted, polled until idle, its result."""
        rep = self.ask(command, *(number(float(a)) for a in args))
        if not rep.ok:
            raise Failed(f"{command} rejected: {rep.rejection}")
        deadline = time.monotonic() + OP_WAIT_S
        while rep.busy:
            if time.monotonic() > deadline:
                raise Failed(f"{command} still busy after {OP_WAIT_S:g} s")
            time.sleep(POLL_S)
            rep = self.ask("status")
        return checked(self.ask("result"), "result")

    def capture(self, rows: int) -> dict[str, np.ndarray]:
        return read_capture(self.link, rows)

    def stop(self) -> Reply:
        rep = checked(self.link.transact("stop", timeout_s=2.0, retries=1), "stop")
        checked(self.ask("clear"), "clear")
        return rep

    def now(self) -> float:
        return checked(self.ask("now"), "now").number("t")

    def pulse(self, settled: bool = False) -> Reply:
        """The suite's pulse; ``settled``: with the rest detection after it (window 0.2 s,
        4 sensor steps, 5 s at most)."""
        rest = (0.2, 4 * self.m.step_m, 5.0) if settled else (0, 0, 0)
        return self.op("pulse", self.m.force_N, self.m.width_s, *rest)


# ---- helpers ----------------------------------------------------------------------------
def raw_line(s: Session, timeout_s: float) -> bytes | None:
    """The next reply line as it came, its terminator included.  An empty line is skipped: the
    LF of an earlier CRLF reply whose CR ended it for the link (a TCP segment can cut between
    the two) is no reply."""
    deadline, buf = time.monotonic() + timeout_s, b""
    while time.monotonic() < deadline:
        buf += s.link.port.read(max(1, getattr(s.link.port, "in_waiting", 0) or 1))
        while b"\n" in buf:
            line, buf = buf[:buf.index(b"\n") + 1], buf[buf.index(b"\n") + 1:]
            if line.strip(b"\r\n"):
                return line
    return None


def wait_idle(s: Session) -> None:
    deadline = time.monotonic() + OP_WAIT_S
    while s.ask("status").busy:
        if time.monotonic() > deadline:
            raise Failed(f"still busy after {OP_WAIT_S:g} s")
        time.sleep(POLL_S)


def elec(s: Session) -> tuple[float, float]:
    rep = checked(s.ask("elec"), "elec")
    return rep.number("i"), rep.number("v")


def restore_limits(s: Session) -> None:
    checked(s.ask("limits", *(number(v) for v in s.m.limits)), "limits")


def show(rep: Reply | None) -> str:
    if rep is None:
        return "nothing"
    return rep.encode().decode("ascii", "replace").strip()
