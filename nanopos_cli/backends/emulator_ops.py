"""What the emulator (backends/emulator.py) does with an operation: the checks before it
accepts one (Limits), the run on its simulated stage, and the ways it can be made to read
docs/protocol.md wrong (``Device.misread``)."""

from __future__ import annotations

import math

import numpy as np

from nanopos_cli.backends.base import Brake, OpResult, Settle
from nanopos_cli.backends.readings import BLOCK_S
from nanopos_cli.errors import LimitError
from nanopos_cli.physics.excitation import emps_reference

ARITY = {"pulse": (5,), "pmove": (7, 8, 11), "holdf": (3,), "holdv": (3,), "settle": (3,),
         "ramp": (4,), "track": range(11, 64)}     # the arguments each operation takes


def check(dev, cmd: str, a: tuple) -> None:
    """The checks a device makes before it accepts (Limits): LimitError, or ValueError for
    arguments it cannot take."""
    if len(a) not in ARITY[cmd]:
        raise ValueError(f"{cmd} takes {ARITY[cmd][0]} arguments, given {len(a)}")
    if not all(math.isfinite(x) for x in a):
        raise ValueError(f"{cmd}: arguments must be finite")
    st = dev.stage
    if cmd == "pulse":
        st.check_pulse(a[0], a[1])
    elif cmd == "pmove":
        brake = Brake(a[8], a[9], a[10]) if len(a) > 10 else None
        st.check_p_move(a[0], a[1], a[2], a[7] if len(a) > 7 else 0.0, brake)
    elif cmd in ("holdf", "holdv"):
        st.check_hold(a[0] if cmd == "holdf" else None, a[0] if cmd == "holdv" else None)
    elif cmd == "ramp":
        st.check_ramp(a[0], a[1])
    elif cmd == "track":
        st.check_track(reference(dev, a), a[3])


def rest_rule(dev, win: float, tol: float, timeout: float) -> Settle:
    """The rest rule as this device applies the request's (or misreads it)."""
    if "rest-window" in dev.misread:        # the window counted in blocks, one short
        win = max(win - BLOCK_S, 1e-9)
    if "rest-tolerance" in dev.misread:     # the tolerance taken as +-tol
        tol = 2 * tol
    return Settle(win, tol, timeout)


def reference(dev, a: tuple) -> np.ndarray:
    rate, kp, kv, fmax, start, span, acc, dwell, repeats, hold = a[:10]
    ref = start + emps_reference(rate, span, tuple(a[10:]), acc, dwell, int(repeats), hold)
    if "track-reference" in dev.misread:         # the first dwell left out
        k = int(round(dwell * rate))
        ref = np.concatenate([ref[k:], np.full(k, ref[-1])])
    return ref


def wander(dev) -> None:
    """The idle-motion misreading: after an operation that rested, the stage is moved
    before the next request is answered (a device that starts motion of its own)."""
    op = dev.op
    if "idle-motion" not in dev.misread or op is None or op.pending or op.wandered \
            or op.result is None or op.result.reason != "rested":
        return
    op.wandered = True
    f = min(2.0 * dev.profile.friction.static, dev.stage.limits.max_force_N)
    dev.stage.pulse(f, 0.02, None)


def run(dev, cmd: str, a: tuple) -> OpResult:
    st = dev.stage
    if dev.faults.stuck:
        return stuck(dev, cmd, a)
    try:
        if cmd == "pulse":
            settle = rest_rule(dev, a[2], a[3], a[4]) if a[2] > 0 else None
            return st.pulse(a[0], a[1], settle)
        if cmd == "pmove":
            # optional: Kd, then the braking curve (deceleration, gain, standoff)
            brake = Brake(a[8], a[9], a[10]) if len(a) > 10 else None
            return st.p_move(a[0], a[1], a[2], Settle(a[3], a[4]), a[5], a[6],
                             a[7] if len(a) > 7 else 0.0, brake)
        if cmd == "holdf":
            return st.hold_force(a[0], a[1], a[2])
        if cmd == "holdv":
            return st.hold_voltage(a[0], a[1], a[2])
        if cmd == "settle":
            return st.settle(rest_rule(dev, a[0], a[1], a[2]))
        if cmd == "ramp":
            return st.ramp_force(a[0], a[1], a[2], a[3])
        ref = reference(dev, a)
        op = st.track(ref, a[0], a[1], a[2], a[3])
        op.samples["ref_m"] = ref[:len(op.samples.get("time_s", ()))]
        return op
    except LimitError as exc:           # (the checks at acceptance passed: it moved)
        dev.flags.add("WL")            # the device's soft limits stopped the drive
        st.stop()
        return OpResult({}, False, reason="limit", info={"message": word(exc)})


def stuck(dev, cmd: str, a: tuple) -> OpResult:
    """A jammed axis: time passes, nothing moves (the encoder reads where it is)."""
    st = dev.stage
    duration = {"pulse": lambda: a[1] + (a[4] if a[2] > 0 else 0.0),
                "pmove": lambda: a[5], "holdf": lambda: a[1], "holdv": lambda: a[1],
                "settle": lambda: 0.0, "ramp": lambda: a[1] / abs(a[0]),
                "track": lambda: 1.0}[cmd]()
    t = st.now() + np.linspace(0.0, duration, 11)
    x = st.read_position(20)
    st.plant.t = float(t[-1])
    samples = {"time_s": t, "position_m": np.full(11, x), "force_N": np.zeros(11),
               "current_A": np.zeros(11), "voltage_V": np.zeros(11),
               "position_true_m": np.full(11, st.true_position())}
    reason = {"pmove": "timeout", "settle": "rested"}.get(cmd, "done")
    return OpResult(samples, cmd != "pmove", x, x, {"breakaway_force_N": None}, reason)


def word(exc: Exception) -> str:
    """An error message as one token (spaces become underscores)."""
    return "_".join(str(exc).split())[:200] or type(exc).__name__
