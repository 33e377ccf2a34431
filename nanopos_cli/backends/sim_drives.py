"""The simulator's breakaway ramp and tracking loop (backends/sim.py's SimStage takes them
from here): each compiled where the plant is (backends/drive_loops.py), and in Python, with the
same numbers (tests/test_kernel.py)."""

from __future__ import annotations

from nanopos_cli.backends.base import OpResult

try:                                    # compiled where numba is installed
    from nanopos_cli.backends import drive_loops
except ImportError:                     # pragma: no cover - numba is a dependency
    drive_loops = None

RAMP_COAST_S = 2.0        # after a breakaway ramp the drive is off: let the stage stop


class RampAndTrack:
    """SimStage's ``_ramp_impl`` and ``_track_impl`` (a mixin: the stage's plant, sensor,
    motor, limits and inner loop)."""

    def _ramp_impl(self, rate, max_force, motion_tol, record_dt_s) -> OpResult:
        rec = self._start_op()
        x0 = self._read_position_impl(20)
        every = max(1, int(round(record_dt_s / 1e-3)))    # the force is updated every ms
        ramp = self._ramp_compiled if self._compiled_ticks() else self._ramp_loop
        broke = ramp(rate, max_force, motion_tol, x0, every, rec)
        aborted = self._aborted
        self._drive_off()
        self._advance(RAMP_COAST_S, 0.0, None, rec, tick_s=0.05)     # let it stop
        self._aborted = self._aborted or aborted
        x1 = self._read_position_impl(20)
        return OpResult(rec.arrays(), True, x0, x1, {"breakaway_force_N": broke},
                        self._reason(None))

    def _ramp_compiled(self, rate, max_force, motion_tol, x0, every, rec) -> float | None:
        """``_ramp_loop`` compiled (backends/drive_loops.py): the same numbers."""
        lim = self.limits
        status, rows, f, v0, broke = drive_loops.drive_ramp(
            self.plant, self.sensor, self.motor.p, rate, max_force, self.deadline_s,
            lim.travel_min_m, lim.travel_max_m, x0, motion_tol, every)
        if f != 0.0:                       # the amplifier as set before the last step
            self.motor.force_mode(f, v0)
        self._ended(status, rows, rec)
        return broke

    def _ramp_loop(self, rate, max_force, motion_tol, x0, every, rec) -> float | None:
        """The force raised by rate every ms from 0 to max_force, a reading after each step;
        the force at which the reading has moved by motion_tol from x0 (None if it did not)."""
        plant, motor = self.plant, self.motor
        f, k, dt = 0.0, 0, 1e-3
        while abs(f) < max_force:
            if plant.t >= self.deadline_s:
                self._abort()
                break
            f = min(max_force, abs(f) + abs(rate) * dt) * (1 if rate > 0 else -1)
            motor.force_mode(f, plant.v)
            plant.advance(f, dt)
            self._check_travel()
            k += 1
            xm = self.sensor.scalar(plant.xs, plant.t)
            if k % every == 0:
                rec.add(plant.t, xm, plant.xs, f, motor.current_A, motor.voltage_V)
            if (xm - x0) * (1 if rate > 0 else -1) >= motion_tol:
                return f
        return None

    def _track_impl(self, ref, rate_Hz, kp, kv, max_force) -> OpResult:
        rec = self._start_op()
        x0 = self._read_position_impl(1)
        x_prev = self.sensor.scalar(self.plant.xs, self.plant.t)
        if self._compiled_ticks():               # _track_loop, compiled
            lim = self.limits
            status, rows = drive_loops.drive_follow(
                self.plant, self.sensor, self.motor.p, ref, rate_Hz, kp, kv, max_force,
                self.deadline_s, lim.travel_min_m, lim.travel_max_m, x_prev)
            self._ended(status, rows, rec)
        else:
            self._track_loop(ref, rate_Hz, kp, kv, max_force, x_prev, rec)
        self._drive_off()
        return OpResult(rec.arrays(), True, x0, self._read_position_impl(1),
                        reason=self._reason(None))

    def _track_loop(self, ref, rate_Hz, kp, kv, max_force, x_prev, rec) -> None:
        """The P-P loop on the reading at rate_Hz, one force per sample of ``ref``."""
        plant, motor = self.plant, self.motor
        dt = 1.0 / rate_Hz
        for r in ref:
            if plant.t >= self.deadline_s:
                self._abort()
                break
            xm = self.sensor.scalar(plant.xs, plant.t)
            v_est = (xm - x_prev) / dt
            x_prev = xm
            f = max(-max_force, min(max_force, kv * (kp * (r - xm) - v_est)))
            motor.force_mode(f, plant.v)
            rec.add(plant.t, xm, plant.xs, f, motor.current_A, motor.voltage_V)
            plant.advance(f, dt)
            self._check_travel()
