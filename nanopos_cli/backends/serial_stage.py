"""The real stage over a serial line: a Stage that speaks docs/protocol.md through pyserial.

Opened by URL (pyserial's ``serial_for_url``): a device path (/dev/ttyUSB0, /dev/pts/3, COM3),
``socket://127.0.0.1:PORT``, ``loop://`` or ``spy://PORT?file=trace.txt`` for a wire trace.
Every request carries an id and a checksum; a reply that is lost, late or garbled is asked for
again with the *same* id, which the device answers from its cache without executing the request
a second time, so a retry never moves the stage twice.  Operations are accepted at once and
polled until the device is idle; the polls are the heartbeat the device's watchdog waits for.
Reads use finite timeouts in a loop, so Ctrl-C gets through: the first stops the stage (and
confirms the stop) before the interrupt goes on.

The wait for a reply (0.5 s) is the address's ``reply_timeout`` when it has one, with units
(``/dev/ttyUSB0?reply_timeout=200ms``; stripped before pyserial sees the address): a lost reply
costs that long (a garbled one is asked for again at once).  The tries of one request then cover at least 2 s, and the acceptance of an
operation at least 5.5 s, whatever the timeout.
"""

from __future__ import annotations

import math
import os
import time

import numpy as np

from nanopos_cli.backends.base import OpResult, Settle, Stage, StopResult
from nanopos_cli.backends.protocol import (
    MAX_LINE,
    Reply,
    Request,
    number,
    parse_reply,
    split_lines,
    to_float,
)
from nanopos_cli.config.limits import Limits
from nanopos_cli.errors import (
    BackendError,
    LimitError,
    ProtocolError,
    SpecError,
    StageFault,
    UnitError,
)
from nanopos_cli.units import parse

BAUDRATE = 115200
QUERY_TIMEOUT_S = 0.5        # a reply to any request (operations reply when accepted)
RETRIES = 3                  # further tries of one request (same id) before giving up
POLL_S = 0.02                # status polls while an operation runs (the heartbeat)
WATCHDOG_S = 2.0             # the device stops a running operation after this much silence
OP_TIMEOUT_FACTOR = 1.5      # wall deadline of an operation: its stage-time bound times this
OP_TIMEOUT_MARGIN_S = 5.0    # ... plus this
CHUNK_ROWS = 40              # sample rows per readback request
STOP_TIMEOUT_S = 1.0         # the wait for a stop's reply, at least
STOP_SPAN_S = 4.0            # ... and the tries of a stop give up after this long


REPLY_TIMEOUT_KEY = "reply_timeout"
MIN_RETRY_SPAN_S = 2.0        # the tries of one request cover at least this long
MIN_ACCEPT_SPAN_S = 5.5       # ... and of the reply that accepts an operation (the emulator
                              # simulates the whole operation first: seconds on a loaded
                              # machine; 10 retries at 0.5 s)


def split_address(url: str) -> tuple[str, float]:
    """(the address pyserial opens, the reply timeout in s): ``reply_timeout=...`` is taken
    out of the address's query, the rest of it is left for pyserial."""
    base, sep, query = url.partition("?")
    if not sep:
        return url, QUERY_TIMEOUT_S
    timeout, rest = QUERY_TIMEOUT_S, []
    for part in query.split("&"):
        key, _eq, value = part.partition("=")
        if key != REPLY_TIMEOUT_KEY:
            rest.append(part)
            continue
        try:
            timeout = parse(value, "time")
        except UnitError as exc:
            raise SpecError(f"{url}: {REPLY_TIMEOUT_KEY}={value!r} is not a time "
                            f"(e.g. 200ms)", field="backend") from exc
        if not 0 < timeout <= 10.0:
            raise SpecError(f"{url}: {REPLY_TIMEOUT_KEY} must be above 0 and at most 10 s",
                            field="backend")
    return (base + "?" + "&".join(rest) if rest else base), timeout


def open_link(url: str, port=None) -> "Link":
    """The link to the device at ``url`` (its reply timeout from the address).  A network
    address is locked on this host for the link's life (a device path is opened exclusively):
    a second run that would drive the same device is refused."""
    address, timeout = split_address(url)
    if port is not None:
        return Link(port, url, timeout_s=timeout)
    lock = device_lock(address) if "://" in address else None
    try:
        link = Link(open_port(address), url, timeout_s=timeout)
    except BaseException:
        if lock is not None:
            lock.close()
        raise
    link.lock = lock
    return link


def device_lock(address: str):
    """An exclusive lock (flock) on a file named for ``address`` in the temporary folder, held
    while the returned file is open; BackendError when another process holds it."""
    try:
        import fcntl
    except ImportError:                   # Windows: no flock; the device's session decides
        return None
    import tempfile
    from urllib.parse import quote
    folder = os.path.join(tempfile.gettempdir(), "nanopos-locks")
    os.makedirs(folder, exist_ok=True)
    path = os.path.join(folder, quote(address.partition("?")[0], safe="") + ".lock")
    f = open(path, "a+", encoding="utf-8")
    try:
        fcntl.flock(f.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError:
        f.seek(0)
        holder = f.read().strip() or "another process"
        f.close()
        raise BackendError(f"{address}: another nanopos run drives this device ({holder}); "
                           f"refused") from None
    f.seek(0)
    f.truncate()
    f.write(f"pid {os.getpid()}")
    f.flush()
    return f


def open_port(url: str, timeout_s: float = 0.05):
    """A pyserial port for ``url``; device paths are opened exclusively (flock)."""
    import serial
    kwargs = {"baudrate": BAUDRATE, "timeout": timeout_s, "write_timeout": 2.0}
    if "://" not in url:
        kwargs["exclusive"] = True
    try:
        return serial.serial_for_url(url, **kwargs)
    except (serial.SerialException, ValueError, OSError) as exc:
        raise BackendError(f"{url}: cannot open the serial port: {exc}") from exc


class Link:
    """Requests and replies on one port: ids 00-99, checksums, timeouts, safe retries."""

    def __init__(self, port, url: str, timeout_s: float = QUERY_TIMEOUT_S,
                 retries: int = RETRIES):
        self.port, self.url, self.timeout_s = port, url, timeout_s
        self.retries = max(retries, math.ceil(MIN_RETRY_SPAN_S / timeout_s) - 1)
        self.accept_retries = math.ceil(MIN_ACCEPT_SPAN_S / timeout_s) - 1
        self._id = -1
        self._buf = b""
        self._lines: list[bytes] = []
        self.round_trips = 0
        self.garbage = 0
        self.lock = None
        self.session = os.urandom(4).hex()
        checked(self.transact("open", self.session), "open")    # ids are this session's

    def _next_id(self) -> int:
        self._id = (self._id + 1) % 100
        return self._id

    def transact(self, command: str, *args, timeout_s: float | None = None,
                 retries: int | None = None) -> Reply:
        req = Request(self._next_id(), command, tuple(str(a) for a in args))
        frame = req.encode()
        tries = (self.retries if retries is None else retries) + 1
        for _attempt in range(tries):
            self._write(frame)
            rep = self._read_reply(req.id, time.monotonic() + (timeout_s or self.timeout_s))
            if rep is None or (rep.id is None and rep.rejection in ("BADCRC", "BADFRAME")):
                self._buf, self._lines = b"", []  # resynchronise: forget what came so far
                continue                         # the same id again: never executed twice
            self.round_trips += 1
            return rep
        raise BackendError(f"{self.url}: no valid reply to {command!r} after "
                           f"{tries} tries (is the stage connected and on?)")

    def _write(self, data: bytes) -> None:
        import serial
        try:
            self.port.write(data)
        except (serial.SerialException, OSError) as exc:
            raise BackendError(f"{self.url}: cannot write: {exc}") from exc

    def _read_reply(self, rid: int, deadline: float) -> Reply | None:
        """The reply with id ``rid`` (or one the device sent without an id), None by the
        deadline or at once when a garbled line came instead (it was most likely this reply:
        waiting on cannot mend it, and the request asked again with its id is never executed
        twice).  Garbled lines are counted and never acted upon; replies to earlier requests
        (late ones) are dropped."""
        import serial
        while True:
            while self._lines:
                try:
                    rep = parse_reply(self._lines.pop(0))
                except ProtocolError:
                    self.garbage += 1
                    if not self._lines:
                        return None
                    continue
                if rep.id == rid or rep.id is None:
                    return rep
            if time.monotonic() >= deadline:
                return None
            try:
                chunk = self.port.read(max(1, getattr(self.port, "in_waiting", 0) or 1))
            except (serial.SerialException, OSError) as exc:
                raise BackendError(f"{self.url}: connection lost: {exc}") from exc
            lines, self._buf = split_lines(self._buf + chunk)
            self._lines += lines
            if len(self._buf) > MAX_LINE:     # no line end in sight: dropped to the next one
                self._buf = b"\0"
                self.garbage += 1

    def close(self) -> None:
        try:
            self.port.close()
        except Exception:  # noqa: BLE001 - closing a port that is already gone
            pass
        if self.lock is not None:
            self.lock.close()
            self.lock = None


def checked(rep: Reply, what: str) -> Reply:
    if rep.ok:
        return rep
    word, msg = rep.rejection, rep.get("msg", "").replace("_", " ")
    if word == "LIMIT":
        raise LimitError(msg or f"the stage refused {what}: beyond its limits")
    if word == "FAULT":
        raise StageFault(f"the stage reports a fault ({''.join(rep.flags) or '--'}): {what}")
    raise ProtocolError(f"the stage rejected {what}: {word}{': ' + msg if msg else ''}")


class SerialStage(Stage):
    """A Stage on the other end of a serial line (or of ``nanopos emulate``)."""

    def __init__(self, url: str, limits: Limits, resolution_m: float, port=None,
                 poll_s: float = POLL_S):
        self.url, self.limits, self.resolution_m, self.poll_s = url, limits, resolution_m, poll_s
        self.link = open_link(url, port)
        try:
            ident = checked(self.link.transact("id"), "id")
            self._identity = {"backend": "serial", "url": url, **ident.values}
            self.simulated = ident.get("simulated") == "1"
            for cmd, args in (("clear", ()), ("watchdog", (number(WATCHDOG_S),)),
                              ("limits", tuple(number(v) for v in (
                                  limits.travel_min_m, limits.travel_max_m, limits.max_force_N,
                                  limits.max_voltage_V, limits.min_width_s,
                                  limits.max_width_s)))):
                checked(self.link.transact(cmd, *args), cmd)
        except BaseException:
            self.link.close()
            raise

    @property
    def identity(self) -> dict:
        return dict(self._identity)

    @property
    def is_simulated(self) -> bool:
        return self.simulated

    def reset_world(self, seed: int, start_m: float) -> None:
        """Simulated devices only: begin a new simulated world (seed, position)."""
        checked(self.link.transact("sim", "reset", seed, number(start_m)), "sim reset")

    # ---- reads ----------------------------------------------------------------------
    def now(self) -> float:
        return checked(self.link.transact("now"), "now").number("t")

    def _read_position_impl(self, n_avg: int) -> float:
        return checked(self.link.transact("pos", n_avg), "pos").number("x")

    def _read_electrical_impl(self):
        r = checked(self.link.transact("elec"), "elec")
        return r.number("i"), r.number("v")

    def true_position(self) -> float | None:
        if not self.simulated:
            return None
        return checked(self.link.transact("sim", "pos"), "sim pos").number("x")

    def truth(self) -> dict:
        if not self.simulated:
            return {}
        r = checked(self.link.transact("sim", "truth"), "sim truth")
        return {k: to_float(v) for k, v in r.values.items()}

    # ---- operations -----------------------------------------------------------------
    def _pulse_impl(self, force_N, width_s, settle) -> OpResult:
        s = settle or Settle(0.0, 0.0, 0.0)
        return self._op("pulse", (force_N, width_s, s.window_s, s.tol_m, s.timeout_s),
                        width_s + s.timeout_s)

    def _p_move_impl(self, target_m, gain, max_force, settle, timeout_s, rate_Hz,
                     damping=0.0, brake=None) -> OpResult:
        # the damping and the braking curve are optional last arguments: a P-only move reads
        # as before
        args = (target_m, gain, max_force, settle.window_s, settle.tol_m, timeout_s, rate_Hz)
        if brake is not None:
            args += (damping, brake.decel_m_per_s2, brake.gain_Ns_per_m, brake.standoff_m)
        elif damping > 0:
            args += (damping,)
        return self._op("pmove", args, timeout_s)

    def _hold_impl(self, force_N, voltage_V, duration_s, record_dt_s) -> OpResult:
        if voltage_V is not None:
            return self._op("holdv", (voltage_V, duration_s, record_dt_s), duration_s)
        return self._op("holdf", (force_N, duration_s, record_dt_s), duration_s)

    def _settle_impl(self, settle) -> OpResult:
        return self._op("settle", (settle.window_s, settle.tol_m, settle.timeout_s),
                        settle.timeout_s)

    def _ramp_impl(self, rate, max_force, motion_tol, record_dt_s) -> OpResult:
        return self._op("ramp", (rate, max_force, motion_tol, record_dt_s),
                        abs(max_force / rate) + 2.0)

    def track_excitation(self, excitation, rate_Hz, kp, kv, max_force_N) -> OpResult:
        """Follow an excitation the device generates from its parameters (not 60 000
        uploaded points)."""
        e = excitation
        self.limits.check_force(max_force_N, "tracking force limit")
        args = (rate_Hz, kp, kv, max_force_N, e.start, e.span, e.acceleration, e.dwell,
                e.repeats, e.hold, *e.speeds)
        duration = 2 * e.repeats * sum(e.span / v + v / e.acceleration + e.dwell
                                       for v in e.speeds) + e.hold + e.dwell
        return self._op("track", args, duration)

    def _track_impl(self, ref, rate_Hz, kp, kv, max_force) -> OpResult:
        raise BackendError("a serial stage tracks an excitation given by its parameters "
                           "(track_excitation), not an uploaded series")

    def _op(self, command: str, args: tuple, bound_s: float) -> OpResult:
        """Start an operation, poll until it ends (Ctrl-C: stop, confirm, re-raise), read its
        result and capture back."""
        rep = checked(self.link.transact(command, *(number(a) for a in args),
                                         retries=self.link.accept_retries), command)
        allowed = bound_s * OP_TIMEOUT_FACTOR + OP_TIMEOUT_MARGIN_S
        deadline = time.monotonic() + allowed
        try:
            while rep.busy:
                if time.monotonic() > deadline:
                    self.stop()
                    raise BackendError(f"{self.url}: {command} did not end within "
                                       f"{allowed:.0f} s; stage stopped")
                time.sleep(self.poll_s)
                rep = checked(self.link.transact("status"), "status")
        except KeyboardInterrupt:
            self.stop()
            raise
        return self._result(command)

    def _result(self, command: str) -> OpResult:
        r = checked(self.link.transact("result"), "result")
        samples = self._samples(("samples",), int(r.number("rows")))
        if self.simulated and samples:
            samples.update(self._samples(("sim", "samples"), int(r.number("rows"))))
        info = {k[5:]: (None if v == "nan" else _value(v)) for k, v in r.values.items()
                if k.startswith("info.")}
        if command == "ramp":
            info.setdefault("breakaway_force_N", None)
        op = OpResult(samples, r.get("rested") == "1", r.number("x0"), r.number("x1"), info,
                      r.get("reason"), r.flags)
        if op.reason == "limit":
            raise LimitError(info.get("message", "a soft limit stopped the drive")
                             .replace("_", " "))
        if op.reason == "fault" or (op.reason == "aborted" and "FW" in r.flags):
            self.stop()
            raise StageFault(f"{self.url}: {command} ended on a device fault (flags "
                             f"{''.join(r.flags)}); the stage is stopped")
        return op

    def _samples(self, request: tuple, rows: int) -> dict[str, np.ndarray]:
        cols: list[str] = []
        values: list[float] = []
        for offset in range(0, rows, CHUNK_ROWS):
            rep = checked(self.link.transact(*request, offset, CHUNK_ROWS), "samples")
            cols = [c for c in rep.get("cols", "").split(",") if c]
            values += [to_float(v) for v in rep.data if "=" not in v]
        if not cols:
            return {}
        a = np.asarray(values, float).reshape(-1, len(cols))
        return {c: a[:, i] for i, c in enumerate(cols)}

    def _stop_impl(self) -> StopResult:
        # a stop waits longer for its reply than a query (the device may be ending an
        # operation), in tries that give up within STOP_SPAN_S on a link that is gone
        wait = max(self.link.timeout_s, STOP_TIMEOUT_S)
        r = checked(self.link.transact("stop", timeout_s=wait,
                                       retries=max(math.ceil(STOP_SPAN_S / wait) - 1, 1)),
                    "stop")
        return StopResult(r.number("force"), r.get("rested") == "1", r.number("x"))

    def close(self) -> None:
        try:
            self.stop()
        finally:
            self.link.close()


def _value(text: str):
    try:
        v = float(text)
    except ValueError:
        return text
    return v if math.isfinite(v) else None
