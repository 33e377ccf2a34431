"""The simulator's breakaway ramp and tracking loop (backends/sim.py's SimStage takes them from
here), each one compiled loop of backends/sim_loops.py."""

from __future__ import annotations

import math

import numpy as np

from nanopos_cli.backends import sim_loops as loops
from nanopos_cli.backends.base import OpResult

RAMP_COAST_S = 2.0        # after a breakaway ramp the drive is off: let the stage stop


class RampAndTrack:
    """SimStage's ``_ramp_impl`` and ``_track_impl`` (a mixin: the stage's plant, sensor,
    motor, limits and inner loops)."""

    def _ramp_impl(self, rate, max_force, motion_tol, record_dt_s) -> OpResult:
        """The force raised by rate every ms from 0 to max_force, a reading after each step;
        the breakaway force: where the reading has moved by motion_tol (None if it did not);
        then the drive off, and the stage left to stop."""
        rec = self._start_op()
        x0 = self._read_position_impl(20)
        every = max(1, int(round(record_dt_s / 1e-3)))    # the force is updated every ms
        lim = self.limits
        c = loops.settings_array(loops.RAMP, rate=rate, max_f=max_force, deadline=self.deadline_s,
                           lo=lim.travel_min_m, hi=lim.travel_max_m, every=every,
                           tol=motion_tol, x0=x0)
        steps = int(math.ceil(max_force / max(abs(rate), 1e-300) / 1e-3))
        rows, out = np.empty((6, steps // every + 4)), np.array([0.0, math.nan])
        status, n = loops.ramp(*self._loop_args(steps), self._mota, c, rows, out)
        if out[0] != 0.0:                  # the amplifier as set before the last step
            self.motor.force_mode(float(out[0]), float(out[1]))
        broke = float(out[0]) if status == loops.BROKE else None
        self._ended(status, rows[:, :n], rec)
        aborted = self._aborted
        self._drive_off()
        self._advance(RAMP_COAST_S, 0.0, None, rec, tick_s=0.05)     # let it stop
        self._aborted = self._aborted or aborted
        x1 = self._read_position_impl(20)
        return OpResult(rec.arrays(), True, x0, x1, {"breakaway_force_N": broke},
                        self._reason(None))

    def _track_impl(self, ref, rate_Hz, kp, kv, max_force) -> OpResult:
        """The P-P loop on the reading at rate_Hz, one force per sample of ``ref``."""
        rec = self._start_op()
        x0 = self._read_position_impl(1)
        x_prev = self.sensor.scalar(self.plant.xs, self.plant.t)
        lim = self.limits
        c = loops.settings_array(loops.FOLLOW, dt=1.0 / rate_Hz, kp=kp, kv=kv, max_f=max_force,
                           deadline=self.deadline_s, lo=lim.travel_min_m, hi=lim.travel_max_m,
                           x_prev=x_prev)
        ref = np.ascontiguousarray(ref, dtype=float)
        rows = np.empty((6, ref.size))
        status, n = loops.follow(*self._loop_args(ref.size), self._mota, c, ref, rows)
        self._ended(status, rows[:, :n], rec)
        self._drive_off()
        return OpResult(rec.arrays(), True, x0, self._read_position_impl(1),
                        reason=self._reason(None))
