"""What every procedure shares: the sink and progress callback types, and the frame (columns)
of an operation's samples that goes to the run journal."""

from __future__ import annotations

from typing import Callable

import numpy as np

from nanopos_cli.backends.base import OpResult

Sink = Callable[[dict], None]
Progress = Callable[[dict], None]


def noop(*_a, **_k):
    return None


def frame_of(op: OpResult, **extra) -> dict:
    """An operation's samples with constant extra columns (phase, pulse index, ...)."""
    n = len(op.samples["time_s"])
    out = dict(op.samples)
    for k, v in extra.items():
        out[k] = np.full(n, v, dtype=object if isinstance(v, str) else float)
    return out


def record(sink: Sink, op: OpResult, **extra) -> None:
    """``sink(frame_of(op, **extra))``, the frame built only where a sink takes it."""
    if sink is not noop:
        sink(frame_of(op, **extra))


# moving a real stage to a procedure's start position (a simulated world begins there)
APPROACH_FORCE_FRACTION = 0.6     # of the force limit
APPROACH_SETTLE = (0.5, 2.0)      # rest window (tau) and tolerance (sensor steps)
APPROACH_TIMEOUT_S = 60.0


def approach(stage, profile, target_m: float, gain_N_per_m: float | None = None,
             max_force_N: float | None = None) -> OpResult:
    """A P move of ``stage`` to ``target_m`` (checked against the limits), until it rests; a
    move that does not come to rest there (a timeout, a limit cycle) is an error, never the
    start of an experiment."""
    from nanopos_cli.backends.base import Settle
    from nanopos_cli.config import derived
    gain = gain_N_per_m or derived.approach_gain(profile)
    force = max_force_N or APPROACH_FORCE_FRACTION * profile.limits.max_force
    settle = Settle(APPROACH_SETTLE[0] * derived.settling_time_s(profile),
                    APPROACH_SETTLE[1] * derived.sensor_step_m(profile))
    op = stage.p_move(target_m, gain, force, settle, APPROACH_TIMEOUT_S)
    if not op.rested:
        from nanopos_cli.errors import BackendError
        raise BackendError(f"the move to the start position {target_m:.6g} m did not come to "
                           f"rest ({op.reason}; at {op.end_position_m:.6g} m); the stage is "
                           f"stopped")
    return op


def brake_of(p):
    """The device's braking curve of a P phase (a PControl); None: the paper's law."""
    if p.brake_m_per_s2 <= 0:
        return None
    from nanopos_cli.backends.base import Brake
    return Brake(p.brake_m_per_s2, p.brake_gain_Ns_per_m, p.brake_standoff_m)
