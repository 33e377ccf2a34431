"""The real stage over a serial line: a Stage that speaks docs/protocol.md through its link
(backends/link.py).

Operations are accepted at once and polled until the device is idle; the polls are the
heartbeat the device's watchdog waits for.  The first Ctrl-C stops the stage (and confirms the
stop) before the interrupt goes on.  At open the host checks what it can of the device's
reading of the page (its protocol version, the time base of a short capture) and refuses, in
one line, a device that would give wrong results.
"""

from __future__ import annotations

import math
import time

from nanopos_cli.backends import readings
from nanopos_cli.backends.base import OpResult, Settle, Stage, StopResult
from nanopos_cli.backends.link import (  # noqa: F401
    QUERY_TIMEOUT_S,
    checked,
    open_link,
    read_capture,
)
from nanopos_cli.backends.protocol import number, to_float
from nanopos_cli.config.limits import Limits
from nanopos_cli.errors import BackendError, Cancelled, LimitError, StageFault

POLL_S = 0.02                # status polls while an operation runs (the heartbeat)
WATCHDOG_S = 2.0             # the device stops a running operation after this much silence
OP_TIMEOUT_FACTOR = 1.5      # wall deadline of an operation: its stage-time bound times this
OP_TIMEOUT_MARGIN_S = 5.0    # ... plus this
PROTOCOL = 1                 # the protocol version this host speaks (docs/protocol.md)
PROBE_S, PROBE_DT_S = 0.02, 0.005   # the capture of no drive that checks the time base
STOP_TIMEOUT_S = 2.0         # the wait for a stop's reply, at least (a device confirms in 2 s)
STOP_SPAN_S = 4.0            # ... and the tries of a stop give up after this long


class SerialStage(Stage):
    """A Stage on the other end of a serial line (or of ``nanopos emulate``)."""

    def __init__(self, url: str, limits: Limits, resolution_m: float, port=None,
                 poll_s: float = POLL_S):
        self.url, self.limits, self.resolution_m, self.poll_s = url, limits, resolution_m, poll_s
        self.cancel = None       # a threading.Event: set, a running operation is cut (stopped)
        self._rested = None      # (x1, tol) of the last operation that ended at rest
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
            self._check_protocol(ident.get("protocol", ""))
            self._check_time_base()
        except BaseException:
            self.link.close()
            raise

    def _check_protocol(self, version: str) -> None:
        if version != str(PROTOCOL):
            raise BackendError(f"{self.url}: the device speaks protocol {version or '?'}; this "
                               f"nanopos speaks {PROTOCOL} (docs/protocol.md); refused")

    def _check_time_base(self) -> None:
        """A short capture with no drive: its times must lie on the device's ``now`` clock
        (docs/protocol.md, Capture), which every rest rule of the host reads them against."""
        for _ in range(2):      # twice: on a clock that starts at 0 with the first, times
            t_a = self.now()    # from an operation's start would read as the clock's
            op = self._op("holdf", (0.0, PROBE_S, PROBE_DT_S), PROBE_S)
            t_b = self.now()
            self._check_times(op.samples.get("time_s"), t_a, t_b)

    def _check_times(self, t, t_a: float, t_b: float) -> None:
        problem = readings.time_base_problem(t, t_a, t_b)
        if problem:
            raise BackendError(f"{self.url}: {problem} (docs/protocol.md, Capture): the host's "
                               f"rest rules would read them wrong; refused")

    @property
    def identity(self) -> dict:
        return dict(self._identity)

    @property
    def is_simulated(self) -> bool:
        return self.simulated

    def reset_world(self, seed: int, start_m: float) -> None:
        """Simulated devices only: begin a new simulated world (seed, position)."""
        self._rested = None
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
        # the rest's first block 0.2 s after the pulse's end, its window after that (Rest)
        return self._op("pulse", (force_N, width_s, s.window_s, s.tol_m, s.timeout_s),
                        width_s + s.timeout_s,
                        rest=(s, lambda t: readings.pulse_end_s(t[0], width_s)
                              + readings.BLOCK_S + s.window_s))

    def _p_move_impl(self, target_m, gain, max_force, settle, timeout_s, rate_Hz,
                     damping=0.0, brake=None) -> OpResult:
        # the damping and the braking curve are optional last arguments: a P-only move reads
        # as before
        args = (target_m, gain, max_force, settle.window_s, settle.tol_m, timeout_s, rate_Hz)
        if brake is not None:
            args += (damping, brake.decel_m_per_s2, brake.gain_Ns_per_m, brake.standoff_m)
        elif damping > 0:
            args += (damping,)
        return self._op("pmove", args, timeout_s,
                        rest=(settle, lambda t: t[0] - readings.PMOVE_ROW_S + settle.window_s))

    def _hold_impl(self, force_N, voltage_V, duration_s, record_dt_s) -> OpResult:
        if voltage_V is None:
            return self._op("holdf", (force_N, duration_s, record_dt_s), duration_s)
        op = self._op("holdv", (voltage_V, duration_s, record_dt_s), duration_s)
        # the held voltage stays on after the hold (docs/protocol.md, Drive state): the
        # next step starts from it, and identify's steady states depend on that
        problem = readings.held_voltage_problem(voltage_V, self._read_electrical_impl()[1])
        if problem:
            self.stop()
            raise BackendError(f"{self.url}: {problem} (docs/protocol.md, Drive state); "
                               f"refused")
        return op

    def _settle_impl(self, settle) -> OpResult:
        return self._op("settle", (settle.window_s, settle.tol_m, settle.timeout_s),
                        settle.timeout_s, rest=(settle, lambda t: t[0] + settle.window_s))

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
        op = self._op("track", args, duration)
        ref_dev = op.samples.pop("ref_m", None)     # a device with track_ref tells its own
        if ref_dev is not None and len(ref_dev):
            from nanopos_cli.physics.excitation import sampled
            problem = readings.track_reference_problem(ref_dev, sampled(e, rate_Hz))
            if problem:
                raise BackendError(f"{self.url}: {problem} (docs/protocol.md, Track); refused")
        return op

    def _track_impl(self, ref, rate_Hz, kp, kv, max_force) -> OpResult:
        raise BackendError("a serial stage tracks an excitation given by its parameters "
                           "(track_excitation), not an uploaded series")

    def _op(self, command: str, args: tuple, bound_s: float, rest=None) -> OpResult:
        """Start an operation, poll until it ends (Ctrl-C: stop, confirm, re-raise), read its
        result and capture back; ``rest``: the rule it was asked to end by and the time its
        first block is judged (from the capture), which the device's end is checked
        against."""
        rep = checked(self.link.transact(command, *(number(a) for a in args),
                                         retries=self.link.accept_retries), command)
        allowed = bound_s * OP_TIMEOUT_FACTOR + OP_TIMEOUT_MARGIN_S
        deadline = time.monotonic() + allowed
        try:
            while rep.busy:
                if self.cancel is not None and self.cancel.is_set():
                    self.stop()
                    raise Cancelled(f"{self.url}: {command} cut by its owner; stage stopped")
                if time.monotonic() > deadline:
                    self.stop()
                    raise BackendError(f"{self.url}: {command} did not end within "
                                       f"{allowed:.0f} s; stage stopped")
                time.sleep(self.poll_s)
                rep = checked(self.link.transact("status"), "status")
        except KeyboardInterrupt:
            self.stop()
            raise
        op = self._result(command)
        self._check_rest(op, rest)
        return op

    def _check_rest(self, op: OpResult, rest) -> None:
        """The device's rest as the page defines it (Rest, Between operations), or refused:
        a stage called at rest too soon or outside the tolerance, or one that moved after it
        rested, would make every result after it wrong."""
        means = op.samples.pop("rest_m", None)
        problem = readings.idle_motion_problem(self._rested, op.start_position_m,
                                               self.resolution_m)
        section = "Between operations"
        if problem is None and rest is not None and op.reason == "rested":
            settle, earliest = rest
            t = op.samples.get("time_s")
            if t is not None and len(t):
                section = "Rest"
                problem = readings.rest_problem(t, means, settle.window_s, settle.tol_m,
                                                earliest(t))
        if problem:
            self.stop()
            raise BackendError(f"{self.url}: {problem} (docs/protocol.md, {section}); refused")
        self._rested = (op.end_position_m, rest[0].tol_m) if (
            rest is not None and op.reason == "rested") else None

    def _result(self, command: str) -> OpResult:
        r = checked(self.link.transact("result"), "result")
        samples = read_capture(self.link, int(r.number("rows")))
        if self.simulated and samples:
            samples.update(read_capture(self.link, int(r.number("rows")), ("sim", "samples")))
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

    def _stop_impl(self) -> StopResult:
        # a stop waits longer for its reply than a query (the device may be ending an
        # operation), in tries that give up within STOP_SPAN_S on a link that is gone
        wait = max(self.link.timeout_s, STOP_TIMEOUT_S)
        r = checked(self.link.transact("stop", timeout_s=wait,
                                       retries=max(math.ceil(STOP_SPAN_S / wait) - 1, 1)),
                    "stop")
        return StopResult(r.number("force"), r.get("rested") == "1", r.number("x"))

    def close(self) -> None:
        """Stop, confirmed, and close; a stage that moved after it last rested, with no
        operation since, is refused here (Between operations): the last result is wrong."""
        rested = self._rested
        try:
            s = self.stop()
        finally:
            self.link.close()
        problem = readings.idle_motion_problem(rested, s.position_m, self.resolution_m,
                                               "stopped")
        if problem:
            raise BackendError(f"{self.url}: {problem} (docs/protocol.md, Between operations); "
                               f"refused")


def _value(text: str):
    try:
        v = float(text)
    except ValueError:
        return text
    return v if math.isfinite(v) else None
