"""Watching the stage come to rest after a pulse, and deciding as soon as the readings allow
(the rule of control/rest.py): short no-drive holds, captured at the sensor's rate (1 ms at
most), fitted by the model's spring-back after each one."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from nanopos_cli.backends.base import Stage
from nanopos_cli.control.rest import (
    DECISIONS,
    K_SIGMA,
    PLAN_PRECISION,
    RestEstimate,
    RestModel,
    SpringBack,
)
from nanopos_cli.control.rest_fit import READ_ON, decide_code, fit_y
from nanopos_cli.procedures.frames import Sink, noop, record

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
    is pulsed from.  The readings' times are the stage's clock (``now``), as the holds
    report them."""
    t_stop = pulse_end_s + sb.stop_after_s
    skip = 0.3 * sb.stop_after_s + 5e-3
    w = _Readings(int(CHUNK_S / record_dt_s) * 8 + 16)
    shaped = sb.shape.size > 0
    ops = []
    while True:
        op = stage.hold_force(0.0, CHUNK_S, record_dt_s=record_dt_s)
        ops.append(op)
        record(sink, op, phase="rest", pulse_index=pulse_index, width_s=float("nan"),
               b_estimate=float("nan"))
        tau_new = op.samples["time_s"] - t_stop
        w.append(tau_new, op.samples["position_m"],
                 np.interp(tau_new, sb.tau_s, sb.shape, left=1.0, right=0.0) if shaped
                 else tau_new)
        elapsed = stage.now() - pulse_end_s
        tau = w.t[:w.n]
        lo = int(np.searchsorted(tau, skip, side="left"))
        rest, now, se, n, consistent = fit_y(shaped, w.y[lo:w.n], w.x[lo:w.n],
                                             model.reading_sd_m, K_SIGMA)
        if n and not consistent and tau.size and tau[-1] > 2 * skip:
            skip *= 2
        code = READ_ON
        if n:
            patient = elapsed >= patience_s
            code = decide_code(rest, now, se, consistent, target_m, tolerance_m, guard_m,
                               K_SIGMA, PLAN_PRECISION,
                               se * (elapsed / max_s) ** 0.5 if patient else None)
        if code != READ_ON or elapsed >= max_s or op.reason != "done":
            est = RestEstimate(float(rest), float(now), float(se), int(n), bool(consistent)) \
                if n else None
            return Watch(DECISIONS[code], est, elapsed, ops)


class _Readings:
    """The watch's readings so far (t from the model's stop), their positions and the shape's
    y at them, in buffers grown by doubling."""

    def __init__(self, size: int):
        self.t, self.x, self.y = np.empty(size), np.empty(size), np.empty(size)
        self.n = 0

    def append(self, t_new: np.ndarray, x_new: np.ndarray, y_new: np.ndarray) -> None:
        m = self.n + t_new.size
        if m > self.t.size:
            size = max(m, 2 * self.t.size)
            self.t, self.x, self.y = (np.resize(a, size) for a in (self.t, self.x, self.y))
        self.t[self.n:m], self.x[self.n:m], self.y[self.n:m] = t_new, x_new, y_new
        self.n = m
