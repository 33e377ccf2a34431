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
