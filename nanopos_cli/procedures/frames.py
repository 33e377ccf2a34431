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


# moving a real stage to a procedure's start position (a simulated world begins there)
APPROACH_STALL_BAND_M = 3e-6      # P gain = F_s / this: the paper's 1e8 N/m on its stage
APPROACH_FORCE_FRACTION = 0.6     # of the force limit
APPROACH_SETTLE = (0.5, 20e-9)    # rest window (s) and tolerance (m)
APPROACH_TIMEOUT_S = 60.0


def approach(stage, profile, target_m: float, gain_N_per_m: float | None = None,
             max_force_N: float | None = None) -> OpResult:
    """A P move of ``stage`` to ``target_m`` (checked against the limits), until it rests."""
    from nanopos_cli.backends.base import Settle
    gain = gain_N_per_m or profile.friction.static / APPROACH_STALL_BAND_M
    force = max_force_N or APPROACH_FORCE_FRACTION * profile.limits.max_force
    return stage.p_move(target_m, gain, force, Settle(*APPROACH_SETTLE), APPROACH_TIMEOUT_S)
