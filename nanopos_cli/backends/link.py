"""The link to a device: requests and replies on one port, ids, checksums, timeouts, retries.

Opened by URL (pyserial's ``serial_for_url``): a device path (/dev/ttyUSB0, /dev/pts/3, COM3),
``socket://127.0.0.1:PORT``, ``loop://`` or ``spy://PORT?file=trace.txt`` for a wire trace.
Every request carries an id and a checksum; a reply that is lost, late or garbled is asked for
again with the *same* id, which the device answers from its cache without executing the request
a second time, so a retry never moves the stage twice.  Reads use finite timeouts in a loop, so
Ctrl-C gets through.

The wait for a reply (0.5 s) is the address's ``reply_timeout`` when it has one, with units
(``/dev/ttyUSB0?reply_timeout=200ms``; stripped before pyserial sees the address): a lost reply
costs that long (a garbled one is asked for again at once).  The tries of one request then
cover at least 2 s, and the acceptance of an operation at least 5.5 s, whatever the timeout.
A device path is opened exclusively (flock); a network address is locked on this host while a
link holds it.
"""

from __future__ import annotations

import math
import os
import time

from nanopos_cli.backends.protocol import (
    MAX_LINE,
    Reply,
    Request,
    parse_reply,
    split_lines,
    to_float,
)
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
CHUNK_ROWS = 40              # sample rows per readback request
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


def open_link(url: str, port=None, strict: bool = True) -> "Link":
    """The link to the device at ``url`` (its reply timeout from the address).  A network
    address is locked on this host for the link's life (a device path is opened exclusively):
    a second run that would drive the same device is refused.  ``strict``: refuse a device
    that answers ``open`` with another session's reply (check-device judges it instead)."""
    address, timeout = split_address(url)
    if port is not None:
        return Link(port, url, timeout_s=timeout, strict=strict)
    lock = device_lock(address) if "://" in address else None
    try:
        link = Link(open_port(address), url, timeout_s=timeout, strict=strict)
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
                 retries: int = RETRIES, strict: bool = True):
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
        rep = checked(self.transact("open", self.session), "open")   # ids are this session's
        if strict and rep.get("session", self.session) != self.session:
            raise BackendError(f"{url}: the device answered this session's open with another "
                               f"session's reply (docs/protocol.md, Sessions and the reply "
                               f"cache): its replies could be to requests of that session; "
                               f"refused")
        # what the device does beyond protocol 1 (a version 1 device tells nothing)
        self.caps = frozenset(c for c in rep.get("caps", "").split(",") if c)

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




def read_capture(link: "Link", rows: int, request: tuple = ("samples",)) -> dict:
    """The capture of the last operation, ``rows`` rows read back in chunks (``samples`` or
    ``sim samples``): a column per name the device's ``cols=`` gives; {} when it has none."""
    import numpy as np
    cols: list[str] = []
    values: list[float] = []
    for offset in range(0, rows, CHUNK_ROWS):
        rep = checked(link.transact(*request, offset, CHUNK_ROWS), "samples")
        if "rows" not in rep.values:         # (a stale reply that happens to carry this id)
            raise BackendError(f"a reply to {' '.join(request)} without rows=: "
                               f"{' '.join(rep.data)[:60]!r}")
        cols = [c for c in rep.get("cols", "").split(",") if c]
        values += [to_float(v) for v in rep.data if "=" not in v]
    if not cols:
        return {}
    a = np.asarray(values, float).reshape(-1, len(cols))
    return {c: a[:, i] for i, c in enumerate(cols)}
