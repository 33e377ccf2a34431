"""Watching the stage come to rest after a pulse, and deciding as soon as the readings allow
(the rule of control/rest.py): short no-drive holds, captured at the sensor's rate (1 ms at
most), fitted by the model's spring-back after each one."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from nanopos_cli.backends.base import Stage
from nanopos_cli.control.rest import RestEstimate, RestModel, SpringBack, decide, fit_rest
from nanopos_cli.procedures.frames import Sink, frame_of, noop

CHUNK_S = 0.1            # one no-drive hold between two looks at the readings


@dataclass
class Watch:
    decision: str | None          # "stop", "pulse" or None (no decision within max_s)
    estimate: RestEstimate | None
    observed_s: float
    ops: list


def watch_rest(stage: Stage, model: RestModel, sb: SpringBack, pulse_end_s: float,
               target_m: float, tolerance_m: float, guard_m: float, max_s: float,
               record_dt_s: float, sink: Sink = noop, pulse_index: int = 0,
               patience_s: float = float("inf")) -> Watch:
    """Hold no drive in CHUNK_S pieces from the pulse's end until ``decide`` answers or
    ``max_s`` has passed.  Readings from before the model's stop plus a margin are left out
    (the stage may coast longer than the model: the margin doubles while the fit is not
    consistent with the sensor's noise).  After ``patience_s`` (a rest window: as long as the
    window rule would wait) a rest that cannot be shown within tolerance by ``max_s`` either
    is pulsed from."""
    t_stop = pulse_end_s + sb.stop_after_s
    skip = 0.3 * sb.stop_after_s + 5e-3
    # the readings so far (t from the stop), room for max_s of them
    size = int(min(max_s, 60.0) / record_dt_s) + 256
    t, x, n = np.empty(size), np.empty(size), 0
    est = None
    ops = []
    while True:
        op = stage.hold_force(0.0, CHUNK_S, record_dt_s=record_dt_s)
        ops.append(op)
        if sink is not noop:
            sink(frame_of(op, phase="rest", pulse_index=pulse_index, width_s=float("nan"),
                          b_estimate=float("nan")))
        t, x, n = _append(t, x, n, op.samples["time_s"] - t_stop, op.samples["position_m"])
        start = int(np.searchsorted(t[:n], skip, side="left"))     # the readings at >= skip
        est = fit_rest(sb, t[:n], x[:n], model.reading_sd_m, start)
        if est is not None and not est.consistent and t[n - 1] > 2 * skip:
            skip *= 2
        elapsed = stage.now() - pulse_end_s
        # patient: the standard error falls as 1 / sqrt(reading time) at best
        se_end = est.se_m * (elapsed / max_s) ** 0.5 if est is not None and \
            elapsed >= patience_s else None
        d = decide(est, target_m, tolerance_m, guard_m, se_at_end_m=se_end)
        if d is not None or elapsed >= max_s or op.reason != "done":
            return Watch(d, est, elapsed, ops)


def _append(t: np.ndarray, x: np.ndarray, n: int, t_new: np.ndarray,
            x_new: np.ndarray) -> tuple[np.ndarray, np.ndarray, int]:
    """The readings ``t_new``, ``x_new`` after the first ``n`` of t, x (grown by doubling)."""
    m = n + t_new.size
    if m > t.size:
        size = max(m, 2 * t.size, 256)
        t, x = np.resize(t, size), np.resize(x, size)
    t[n:m], x[n:m] = t_new, x_new
    return t, x, m
