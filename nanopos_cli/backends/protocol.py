"""The nanopos serial protocol as data: framing, checksum, pure encode and parse.

A request is one line ``/<id> <command> [arguments...]:<CC>`` ended by LF (CR or CRLF also
accepted); a reply is ``@<id> <OK|RJ> <IDLE|BUSY> <flags> [data...]:<CC>`` ended by CRLF.
``id`` is two decimal digits (00-99) echoed in the reply (``--`` when the device could not read
the request's id); ``CC`` is the LRC of everything between the leading character and the colon
(the low byte of the sum, two's complement, two upper-case hex digits: Zaber's ASCII checksum).
``flags`` is ``--`` or the device's two-letter flags run together (``WLFW``).  Data are
``key=value`` pairs and bare values; numbers are written so that they read back exactly
(Python's repr of a float).  docs/protocol.md is the whole specification; this module is its
executable form, and nothing here does I/O.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass, field

from nanopos_cli.errors import ProtocolError

MAX_LINE = 8192                     # bytes; a longer line is a framing error
FLAG_CODES = ("WL", "FO", "FS", "FW", "FF", "NI")
REJECTIONS = ("BADFRAME", "BADCRC", "BADCOMMAND", "BADDATA", "BUSY", "LIMIT", "NOSIM", "FAULT",
              "NORESULT")
_ID = re.compile(r"^\d\d$")
_TOKEN = re.compile(r"^[\x21-\x7e]+$")       # printable, no space


def lrc(body: str) -> str:
    """Zaber's LRC: two's complement of the low byte of the byte sum, as two hex digits."""
    return "%02X" % (-sum(body.encode("ascii")) & 0xFF)


def number(x: float | int) -> str:
    """A number as it goes on the wire: exact (repr), 'nan', 'inf', '-inf'."""
    if isinstance(x, bool):
        return "1" if x else "0"
    if isinstance(x, int):
        return str(x)
    x = float(x)
    if math.isnan(x):
        return "nan"
    return repr(x) if math.isfinite(x) else ("inf" if x > 0 else "-inf")


def to_float(text: str) -> float:
    try:
        return float(text)
    except ValueError:
        raise ProtocolError(f"not a number: {text!r}") from None


@dataclass(frozen=True)
class Request:
    id: int
    command: str
    args: tuple[str, ...] = ()

    def encode(self) -> bytes:
        body = " ".join((f"{self.id:02d}", self.command, *self.args))
        return f"/{body}:{lrc(body)}\n".encode("ascii")


@dataclass(frozen=True)
class Reply:
    id: int | None                  # None: the device could not read the request's id
    ok: bool
    busy: bool
    flags: tuple[str, ...] = ()
    data: tuple[str, ...] = ()
    values: dict = field(default_factory=dict, compare=False)

    def encode(self) -> bytes:
        fl = "".join(self.flags) or "--"
        rid = "--" if self.id is None else f"{self.id:02d}"
        body = " ".join((rid, "OK" if self.ok else "RJ", "BUSY" if self.busy else "IDLE", fl,
                         *self.data))
        return f"@{body}:{lrc(body)}\r\n".encode("ascii")

    @property
    def rejection(self) -> str | None:
        return None if self.ok else (self.data[0] if self.data else "BADDATA")

    def get(self, key: str, default=None):
        return self.values.get(key, default)

    def number(self, key: str) -> float:
        if key not in self.values:
            raise ProtocolError(f"reply has no {key!r}: {' '.join(self.data)[:80]}")
        return to_float(self.values[key])


def reply(rid: int | None, ok: bool = True, busy: bool = False, flags=(), *data, **kv) -> Reply:
    """A reply with bare ``data`` and ``key=value`` pairs (numbers written exactly)."""
    parts = [str(d) for d in data] + [f"{k}={v if isinstance(v, str) else number(v)}"
                                      for k, v in kv.items()]
    return Reply(rid, ok, busy, tuple(flags), tuple(parts), _pairs(parts))


def _pairs(parts) -> dict:
    return dict(p.split("=", 1) for p in parts if "=" in p)


def _frame(line: bytes, lead: str) -> tuple[str, list[str]]:
    """Check framing and checksum of one line (terminator stripped); the body's tokens."""
    if len(line) > MAX_LINE:
        raise ProtocolError("line too long")
    try:
        text = line.decode("ascii")
    except UnicodeDecodeError:
        raise ProtocolError("not ASCII") from None
    if not text.startswith(lead):
        raise ProtocolError(f"a frame starts with {lead!r}")
    body, sep, cc = text[1:].rpartition(":")
    if not sep or len(cc) != 2:
        raise ProtocolError("no checksum")
    if cc != lrc(body):       # two upper-case hex digits (serial.md): "d6" is a changed byte
        raise ProtocolError("bad checksum")
    tokens = body.split(" ")
    if any(not _TOKEN.match(t) for t in tokens):
        raise ProtocolError("empty or unprintable token")
    return body, tokens


def parse_request(line: bytes) -> Request:
    """A request line (without its terminator), or ProtocolError; never acts on a frame
    whose checksum does not match."""
    _body, tokens = _frame(line, "/")
    if len(tokens) < 2 or not _ID.match(tokens[0]):
        raise ProtocolError("a request is '/<id> <command> ...'")
    return Request(int(tokens[0]), tokens[1], tuple(tokens[2:]))


def parse_reply(line: bytes) -> Reply:
    """A reply line (without its terminator), or ProtocolError."""
    _body, tokens = _frame(line, "@")
    if len(tokens) < 4:
        raise ProtocolError("a reply is '@<id> <OK|RJ> <IDLE|BUSY> <flags> ...'")
    rid, status, state, flags = tokens[:4]
    if not (_ID.match(rid) or rid == "--") or status not in ("OK", "RJ") or \
            state not in ("IDLE", "BUSY"):
        raise ProtocolError("malformed reply header")
    if flags == "--":
        fl = ()
    else:
        fl = tuple(flags[i:i + 2] for i in range(0, len(flags), 2))
        if len(flags) % 2 or any(f not in FLAG_CODES for f in fl):
            raise ProtocolError(f"unknown flags {flags!r}")
    data = tuple(tokens[4:])
    return Reply(None if rid == "--" else int(rid), status == "OK", state == "BUSY", fl, data,
                 _pairs(data))


def split_lines(buffer: bytes) -> tuple[list[bytes], bytes]:
    """Complete lines of ``buffer`` (CR, LF or CRLF ended; empty lines dropped), and the
    unterminated rest."""
    *lines, rest = buffer.replace(b"\r\n", b"\n").replace(b"\r", b"\n").split(b"\n")
    return [ln for ln in lines if ln], rest
