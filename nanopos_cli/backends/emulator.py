"""A virtual stage controller: the simulator behind the serial protocol (docs/protocol.md).

``Device.handle(line, wall_s)`` takes one request line and returns the reply bytes (or None
when an injected fault drops it); the server (emulator_server.py) only moves bytes.  The device
keeps the last replies of the host's session by request id, so a request repeated with the
same id (a host retrying after a lost reply) is answered again without being executed again: no
pulse is ever applied twice.  A session begins with ``open <token>`` (a new token forgets the
previous session's replies).  An operation is accepted on its arguments and the limits alone
(emulator_ops.check) and simulated after its reply is out, before the next request is
answered; it runs on the simulator's virtual clock, the device reports BUSY for its stage-time
duration divided by ``speed`` (inf: done at once), and a stop or the watchdog inside that
window aborts it where it had got to (re-run from a snapshot up to that stage time).  A simulator channel (``sim ...``) lets a host re-seed the simulated world and read
its truth; a real device answers it with RJ NOSIM.
"""

from __future__ import annotations

import copy
import math
import threading
from collections import OrderedDict
from dataclasses import dataclass

import numpy as np

from nanopos_cli import __version__
from nanopos_cli.backends import emulator_ops as ops
from nanopos_cli.backends.base import OpResult
from nanopos_cli.backends.emulator_faults import MISREADINGS, Faults  # noqa: F401
from nanopos_cli.backends.protocol import Reply, number, parse_request, reply, to_float
from nanopos_cli.config.limits import Limits
from nanopos_cli.config.profile import StageProfile
from nanopos_cli.errors import LimitError, NanoposError, ProtocolError

PROTOCOL_VERSION = 1
CACHE = 50                   # replies kept by id (ids cycle through 100)
CHUNK_ROWS = 40              # sample rows per readback reply
OPS = ("pulse", "pmove", "holdf", "holdv", "settle", "ramp", "track")
CAPS = ("track_ref", "rest_means")   # what it does beyond protocol 1 (told at ``open``)
CAPTURE = ("time_s", "position_m", "force_N", "current_A", "voltage_V", "ref_m", "rest_m")


@dataclass
class _Op:
    kind: str
    args: tuple
    snapshot: object
    t0: float
    wall0: float
    result: OpResult | None = None
    duration_s: float = 0.0
    pending: bool = True          # accepted, not yet simulated
    wandered: bool = False        # (the idle-motion misreading has moved the stage after it)


class Device:
    def __init__(self, profile: StageProfile, seed: int = 0, start_m: float = 0.0,
                 speed: float = math.inf, sim_channel: bool = True,
                 faults: Faults | None = None, misread: tuple[str, ...] = ()):
        self.profile, self.speed, self.sim_channel = profile, speed, sim_channel
        unknown = set(misread) - set(MISREADINGS)
        if unknown:
            raise NanoposError(f"unknown misreading {sorted(unknown)[0]!r}: one of "
                               f"{', '.join(MISREADINGS)}")
        self.misread = frozenset(misread)
        self.faults = faults or Faults()
        self.cache: OrderedDict[int, bytes] = OrderedDict()    # this session's replies by id
        self.session = ""
        self.flags: set[str] = set()
        self.watchdog_s = 0.0
        self.last_rx = 0.0
        self.requests = 0
        self.executed: dict[str, int] = {k: 0 for k in OPS + ("rig_load",)}
        self.history: list[tuple[str, tuple]] = []     # every operation run, in order
        self.injected = {"dropped": 0, "corrupted": 0, "unanswered": 0}   # faults made
        self.motion_ops = 0
        self.op: _Op | None = None          # the operation running or last run
        self.samples: dict[str, np.ndarray] = {}
        self.rig = None
        self._simulating = threading.RLock()   # a look from another thread waits for it
        self.reset_world(seed, start_m)

    # ---- the world ------------------------------------------------------------------
    def reset_world(self, seed: int, start_m: float) -> None:
        from nanopos_cli.backends.factory import open_stage
        self.seed = seed
        self.stage = open_stage(self.profile, "sim", seed, start_m=start_m)
        self.hard_limits = self.stage.limits
        self.op, self.samples = None, {}
        self._apply_limits()

    def _apply_limits(self) -> None:
        """The host's soft limits, within the device's own (the world's travel and drive)."""
        h, d = getattr(self, "host_limits", None), self.hard_limits
        if h is None:
            return
        self.stage.limits = Limits(max(h.travel_min_m, d.travel_min_m),
                                   min(h.travel_max_m, d.travel_max_m),
                                   min(h.max_force_N, d.max_force_N),
                                   min(h.max_voltage_V, d.max_voltage_V),
                                   max(h.min_width_s, d.min_width_s),
                                   min(h.max_width_s, d.max_width_s))

    @property
    def force_N(self) -> float:
        """The force the drive applies now (the emulator's confirmation of a stop)."""
        return float(self.stage._force)

    def busy(self, wall_s: float) -> bool:
        with self._simulating:
            self.advance()
            op = self.op
            return op is not None and op.result is not None and \
                wall_s < op.wall0 + op.duration_s / self.speed

    # ---- one request ----------------------------------------------------------------
    def handle(self, line: bytes, wall_s: float) -> bytes | None:
        """The reply to one request line (terminator stripped), or None (dropped)."""
        self.tick(wall_s)
        ops.wander(self)
        f = self.faults
        if f.disconnect_after and self.requests >= f.disconnect_after:
            self.injected["unanswered"] += 1
            return None
        try:
            req = parse_request(line)
        except ProtocolError as exc:
            word = "BADCRC" if "checksum" in str(exc) else "BADFRAME"
            return reply(None, False, self.busy(wall_s), self._flags(), word).encode()
        self.requests += 1
        self.last_rx = wall_s
        if req.command == "open" and req.args and req.args[0] != self.session:
            self.session = req.args[0]                 # a new host session: ids start anew
            if "session-cache" not in self.misread:
                self.cache.clear()
        if req.id in self.cache:                      # a retry: answer, do not execute again
            return self._inject(self.cache[req.id])
        try:
            rep = self._dispatch(req.command, req.args, wall_s)
        except LimitError as exc:
            rep = reply(req.id, False, False, self._flags(), "LIMIT", msg=ops.word(exc))
        except (NanoposError, ValueError, IndexError) as exc:
            rep = reply(req.id, False, self.busy(wall_s), self._flags(), "BADDATA",
                        msg=ops.word(exc))
        out = Reply(req.id, rep.ok, rep.busy, rep.flags, rep.data).encode()
        self.cache[req.id] = out
        while len(self.cache) > CACHE:
            self.cache.popitem(last=False)
        return self._inject(out)

    def tick(self, wall_s: float) -> None:
        """The device's own clock: when the host has been silent longer than watchdog_s, the
        watchdog stops a running operation, or removes the drive a hold left on."""
        self.advance()
        if not self.watchdog_s or wall_s - self.last_rx <= self.watchdog_s:
            return
        if self.busy(wall_s):
            self._abort(wall_s, "FW")
        elif self.stage._force != 0.0:        # a hold's drive left on: removed too
            self.stage._drive_off()
            self.flags.add("FW")

    def _inject(self, out: bytes) -> bytes | None:
        f = self.faults
        if f.drop and f.rng.random() < f.drop:
            self.injected["dropped"] += 1
            return None
        if f.corrupt and f.rng.random() < f.corrupt:
            self.injected["corrupted"] += 1
            i = int(f.rng.integers(1, max(2, len(out) - 5)))
            out = out[:i] + bytes([(out[i] + 1 - 32) % 94 + 32 + (out[i] == 125)]) + out[i + 1:]
        return out

    def _flags(self) -> tuple[str, ...]:
        return tuple(sorted(self.flags))

    def _ok(self, rid_busy=False, *data, **kv) -> Reply:
        return reply(0, True, rid_busy, self._flags(), *data, **kv)

    # ---- commands -------------------------------------------------------------------
    def _dispatch(self, cmd: str, a: tuple, wall: float) -> Reply:
        if cmd == "ping":
            return self._ok(self.busy(wall))
        if cmd == "open":
            return self._ok(self.busy(wall), protocol=str(PROTOCOL_VERSION),
                            caps=",".join(CAPS), session=self.session)
        if cmd == "id":
            return self._ok(False, name="nanopos-emulator", version=__version__,
                            protocol=str(PROTOCOL_VERSION), stage=self.profile.name,
                            seed=str(self.seed), simulated="1" if self.sim_channel else "0")
        if cmd == "status":
            op = self.op
            busy = self.busy(wall)
            reason = op.result.reason if (op and op.result and not busy) else "none"
            return self._ok(busy, reason=reason)
        if cmd == "stop":
            return self._stop(wall)
        if self.busy(wall) and cmd not in ("pos", "now", "elec", "watchdog"):
            return reply(0, False, True, self._flags(), "BUSY")
        if cmd == "watchdog":
            self.watchdog_s = max(0.0, to_float(a[0]))
            return self._ok()
        if cmd == "clear":
            self.flags.clear()
            return self._ok()
        if cmd == "limits":
            limits = Limits(*[to_float(x) for x in a[:6]])
            if "limits" not in self.misread:
                self.host_limits = limits
                self._apply_limits()
            return self._ok()
        if cmd == "pos":
            return self._ok(self.busy(wall), x=self.stage.read_position(int(a[0]) if a else 1))
        if cmd == "now":
            return self._ok(self.busy(wall), t=self.stage.now())
        if cmd == "elec":
            return self._ok(self.busy(wall), i=self.stage.read_current(),
                            v=self.stage.read_voltage())
        if cmd in OPS:
            return self._start(cmd, a, wall)
        if cmd == "result":
            return self._result()
        if cmd == "samples":
            return self._samples(int(a[0]), int(a[1]), CAPTURE)
        if cmd == "sim":
            return self._sim(a)
        if cmd == "rig":
            return self._rig(a)
        return reply(0, False, False, self._flags(), "BADCOMMAND")

    def _start(self, cmd: str, a: tuple, wall: float) -> Reply:
        """Accept an operation on its arguments and the limits alone (a refusal leaves no
        trace); it is simulated after the reply, before the next request is answered."""
        args = tuple(to_float(x) for x in a)
        ops.check(self, cmd, args)
        self.op = _Op(cmd, args, copy.deepcopy(self.stage) if math.isfinite(self.speed)
                      else None, self.stage.now(), wall)
        self.executed[cmd] += 1
        self.history.append((cmd, args))
        return self._ok(math.isfinite(self.speed), accepted=cmd)

    def advance(self) -> None:
        """Simulate the operation accepted last, if it has not been yet."""
        with self._simulating:
            op = self.op
            if op is not None and op.pending:
                self._simulate(op)

    def _simulate(self, op: _Op) -> None:
        op.pending = False
        cmd, args = op.kind, op.args
        motion = cmd != "settle"
        fault = motion and self.faults.fault_after and \
            self.motion_ops + 1 == self.faults.fault_after
        if fault:                        # a device fault half-way through the operation
            snap = copy.deepcopy(self.stage)
            probe = ops.run(self, cmd, args)
            self.stage = snap
            self.stage.deadline_s = op.t0 + 0.5 * (probe.samples["time_s"][-1] - op.t0
                                                   if len(probe.samples["time_s"]) else 0.0)
        self.stage.rest_means = np.empty(0)
        op.result = ops.run(self, cmd, args)
        self.motion_ops += motion
        self.stage.deadline_s = math.inf
        if fault:
            self.stage.stop()
            op.result.reason = "fault"
            self.flags.add("FF")
        op.duration_s = self.stage.now() - op.t0
        if "hold-off" in self.misread and cmd in ("holdf", "holdv"):
            self.stage._drive_off()
        if "time-base" in self.misread and len(op.result.samples.get("time_s", ())):
            op.result.samples = {**op.result.samples,
                                 "time_s": op.result.samples["time_s"] - op.t0}
        self._keep(op.result)

    def _keep(self, result: OpResult) -> None:
        """An operation's capture kept for read-back, with ``rest_m`` (the block means its rest
        rule judged, nan elsewhere: capability rest_means) where a rest was watched."""
        samples = result.samples
        rest = self.stage.rest_means
        if len(rest) and len(samples.get("time_s", ())):
            col = np.full(len(samples["time_s"]), np.nan)
            col[len(col) - len(rest):] = rest
            samples = {**samples, "rest_m": col}
        self.samples = result.samples = samples

    def _abort(self, wall: float, flag: str) -> None:
        """Stop the running operation at the stage time it had reached at ``wall``."""
        with self._simulating:          # a look from another thread sees it running or ended
            self._cut(wall, flag)

    def _cut(self, wall: float, flag: str) -> None:
        op = self.op
        t_abort = op.t0 + (wall - op.wall0) * self.speed
        self.stage = op.snapshot
        self.stage.deadline_s = t_abort
        op.result = ops.run(self, op.kind, op.args)
        self.stage.deadline_s = math.inf
        op.result.reason = "aborted"
        op.duration_s = self.stage.now() - op.t0
        op.wall0 = wall - op.duration_s / self.speed      # it is over now
        self._keep(op.result)
        self.flags.add(flag)

    def _stop(self, wall: float) -> Reply:
        if self.busy(wall):
            self._abort(wall, "NI")
        if self.rig is not None and self.op is not None and self.op.kind.startswith("rig"):
            return self._ok(False, force=0.0, rested="1", x=float("nan"))
        s = self.stage.stop()
        return self._ok(False, force=s.force_N, rested="1" if s.rested else "0",
                        x=self.stage.read_position(20))

    def _result(self) -> Reply:
        op = self.op
        if op is None or op.result is None:
            return reply(0, False, False, self._flags(), "NORESULT")
        r = op.result
        rows = len(r.samples.get("time_s", ()))
        info = {f"info.{k}": (v if isinstance(v, str) else number(v)) for k, v in r.info.items()
                if v is not None}
        return self._ok(False, op=op.kind, reason=r.reason, rested="1" if r.rested else "0",
                        x0=r.start_position_m, x1=r.end_position_m, rows=str(rows), **info)

    def _samples(self, offset: int, count: int, cols: tuple[str, ...]) -> Reply:
        n = len(self.samples.get("time_s", ()))
        count = max(0, min(count, CHUNK_ROWS, n - offset))
        have = [c for c in cols if c in self.samples]
        vals = [number(float(self.samples[c][i])) for i in range(offset, offset + count)
                for c in have]
        return self._ok(False, f"cols={','.join(have)}", f"rows={count}", *vals)

    def _sim(self, a: tuple) -> Reply:
        if not self.sim_channel:
            return reply(0, False, False, self._flags(), "NOSIM")
        sub = a[0]
        if sub == "reset":
            self.reset_world(int(a[1]), to_float(a[2]))
            return self._ok()
        if sub == "pos":
            return self._ok(False, x=self.stage.true_position())
        if sub == "truth":
            return self._ok(False, **{k: float(v) for k, v in self.stage.truth().items()})
        if sub == "samples":
            return self._samples(int(a[1]), int(a[2]), ("position_true_m",))
        if sub == "rig":
            from nanopos_cli.backends.slide import SimSlide
            self.rig = SimSlide(self.profile, int(a[1]))
            return self._ok(False, slide_friction_N=self.rig.slide_friction_N)
        if sub == "rigtruth":
            return self._ok(False, **self.rig.truth())
        return reply(0, False, False, self._flags(), "BADCOMMAND")

    def _rig(self, a: tuple) -> Reply:
        if self.rig is None:                      # no rig: the rig commands do not exist
            return reply(0, False, False, self._flags(), "BADCOMMAND", msg="no_rig")
        sub, v = a[0], [to_float(x) for x in a[1:]]
        self.op = _Op("rig_" + sub, tuple(v), None, 0.0, 0.0, pending=False)
        if sub == "reset":
            self.rig.reset()
            self.op.result = OpResult({}, True, reason="done")
            return self._ok()
        try:
            if sub == "load":
                self.executed["rig_load"] += 1
                t, x = self.rig.load(v[0], v[1], v[2])
            elif sub == "release":
                t, x = self.rig.release(v[0], v[1])
            else:
                return reply(0, False, False, self._flags(), "BADCOMMAND")
            reason = "done"
        except LimitError:
            t, x, reason = np.zeros(0), np.zeros(0), "limit"
        self.samples = {"time_s": np.asarray(t), "position_m": np.asarray(x)}
        self.op.result = OpResult(self.samples, True, reason=reason)
        return self._ok(False, reason=reason, rows=str(len(t)))


