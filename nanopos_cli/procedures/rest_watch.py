"""Watching the stage come to rest after a pulse, and deciding as soon as the readings allow
(the rule of control/rest.py): short no-drive holds, captured at the sensor's rate (1 ms at
most), fitted by the model's spring-back after each one."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from nanopos_cli.backends.base import OpResult, Stage
from nanopos_cli.backends.recorder import COLUMNS
from nanopos_cli.control import rest_fit
from nanopos_cli.control.rest import (
    DECISIONS,
    K_SIGMA,
    PLAN_PRECISION,
    RestEstimate,
    RestModel,
    SpringBack,
)
from nanopos_cli.control.rest_fit import READ_ON
from nanopos_cli.procedures import rest_watch_kernel as watch_kernel
from nanopos_cli.procedures.frames import Sink, noop, record

CHUNK_S = 0.1            # one no-drive hold between two looks at the readings
REC_HOLDS = 12           # the compiled holds recorded per call (a watch takes about 6)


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
    w = _Readings(int(min(max_s, 60.0) / record_dt_s) + 256, 0.3 * sb.stop_after_s + 5e-3)
    rule = (sb.tau_s, sb.shape, model.reading_sd_m, K_SIGMA)
    goal = (patience_s, max_s, target_m, tolerance_m, guard_m, PLAN_PRECISION)
    n_chunk = max(1, int(round(CHUNK_S / record_dt_s)))
    # the compiled holds' records, REC_HOLDS at a time
    rec = np.empty((min(REC_HOLDS, int(max_s / CHUNK_S) + 2), 6, n_chunk))
    ends = np.empty((rec.shape[0], 2))
    compiled = True
    ops = []
    while True:
        if compiled:
            # as many holds as the simulator can take compiled (None: it cannot); where it
            # hands back without one (the sensor's next noise buffer, the buffers full), one
            # hold in Python
            out = stage.hold_loop(record_dt_s, watch_kernel.watch, CHUNK_S, record_dt_s,
                                  t_stop, pulse_end_s, w.t, w.x, w.n, w.ny, w.skip, rec, ends,
                                  *rule, w.work, w.acc, *goal)
            compiled = out is not None
            if compiled:
                ended, w.n, w.ny, done, w.skip, *res = out
                ops += _ops(rec, ends, done, sink, pulse_index)
                if ended:
                    return Watch(DECISIONS[res[0]], _estimate(*res[1:6]), res[-1], ops)
                if done:
                    continue
        op = stage.hold_force(0.0, CHUNK_S, record_dt_s=record_dt_s)
        ops.append(op)
        record(sink, op, phase="rest", pulse_index=pulse_index, width_s=float("nan"),
               b_estimate=float("nan"))
        w.append(op.samples["time_s"] - t_stop, op.samples["position_m"])
        elapsed = stage.now() - pulse_end_s
        code, *fit, w.skip, w.ny = rest_fit.look(*rule[:2], w.t, w.x, w.n, w.ny, w.skip,
                                                 *rule[2:], w.work, w.acc, elapsed, *goal)
        if code != READ_ON or elapsed >= max_s or op.reason != "done":
            return Watch(DECISIONS[code], _estimate(*fit), elapsed, ops)


def _estimate(rest, now, se, n, consistent) -> RestEstimate | None:
    return RestEstimate(float(rest), float(now), float(se), int(n), bool(consistent)) \
        if n else None


def _ops(rec: np.ndarray, ends: np.ndarray, done: int, sink: Sink, pulse_index: int) -> list:
    """The compiled holds as operations: one per hold where a sink records them, else one for
    all (the positioning run reads only their true positions)."""
    if not done:
        return []
    if sink is noop:
        rows = np.concatenate(rec[:done], axis=1)        # a copy: rec is written again
        return [OpResult(dict(zip(COLUMNS, rows)), True, float(ends[0, 0]),
                         float(ends[done - 1, 1]), reason="done")]
    ops = []
    for c in range(done):
        op = OpResult(dict(zip(COLUMNS, rec[c].copy())), True, float(ends[c, 0]),
                      float(ends[c, 1]), reason="done")
        record(sink, op, phase="rest", pulse_index=pulse_index, width_s=float("nan"),
               b_estimate=float("nan"))
        ops.append(op)
    return ops


class _Readings:
    """The watch's readings so far (t from the model's stop), in buffers grown by doubling, the
    fit's work rows beside them (the shape's y at the first ny readings, and the residuals),
    and the skip (readings before it are not fitted)."""

    def __init__(self, size: int, skip: float):
        self.t, self.x, self.work = np.empty(size), np.empty(size), np.empty((2, size))
        self.acc = np.zeros(rest_fit.ACC_SIZE)      # the look's sums (rest_fit.look)
        self.n, self.ny, self.skip = 0, 0, skip

    def append(self, t_new: np.ndarray, x_new: np.ndarray) -> None:
        m = self.n + t_new.size
        if m > self.t.size:
            size = max(m, 2 * self.t.size, 256)
            self.t, self.x = np.resize(self.t, size), np.resize(self.x, size)
            self.work, self.ny = np.empty((2, size)), 0
        self.t[self.n:m], self.x[self.n:m] = t_new, x_new
        self.n = m
