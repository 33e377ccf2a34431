"""The simulator backend: the plant of physics/plant.py behind the Stage interface.

Virtual clock (the plant's own time), never sleeps; deterministic for a seed.  The sensor is
sampled at its rate between plant steps (positions interpolated within a step, which is exact
to far below the resolution at these speeds).  Samples are recorded in blocks of ``tick``.
"""

from __future__ import annotations

import math

import numpy as np

from nanopos_cli import __version__
from nanopos_cli.backends.base import OpResult, Settle, Stage, StopResult
from nanopos_cli.backends.p_loop import DEADLINE, RESTED, TRAVEL, PLoop, run_python
from nanopos_cli.backends.recorder import Recorder
from nanopos_cli.backends.sim_drives import RampAndTrack
from nanopos_cli.config.limits import Limits
from nanopos_cli.errors import LimitError
from nanopos_cli.physics.fast_plant import CompiledPlant, new_plant
from nanopos_cli.physics.motor import DriveParams, Motor
from nanopos_cli.physics.plant import PlantParams
from nanopos_cli.physics.sensor import Interferometer, SensorParams

try:                                    # the compiled P loop where numba is installed
    from nanopos_cli.backends import drive_loops, p_loop_kernel
except ImportError:                     # pragma: no cover - numba is a dependency
    drive_loops = p_loop_kernel = None

FINE_CAPTURE_S = 0.01     # holds captured finer than this: plant steps, readings interpolated
HOLD_READS = 20           # a hold's position reads before and after: the mean of this many
STOP_TIMEOUT_S = 2.0      # a stop waits at most this long (stage time) for the slide to stick


class SimStage(RampAndTrack, Stage):
    def __init__(self, plant_params: PlantParams, drive: DriveParams, sensor: SensorParams,
                 limits: Limits, seed: int = 0, start_m: float = 0.0, name: str = "sim"):
        self.plant = new_plant(plant_params, seed=seed, x0_m=start_m)
        self.motor = Motor(drive)
        self._emf_stiff = self.motor.stiff(plant_params.mass_kg)   # voltage mode: see _advance
        drift = plant_params.effects.thermal_drift
        self.sensor = Interferometer(sensor, np.random.default_rng([seed, 0x5E45]),
                                     drift.offset if drift else None)
        self.limits = limits
        self.resolution_m = sensor.resolution_m
        self.seed = seed
        self.name = name
        self._force = 0.0
        # an emulated device aborts an operation at this stage time (the host's stop or the
        # watchdog); the operation then ends with reason "aborted" and the drive off
        self.deadline_s = math.inf
        self._aborted = False

    @property
    def identity(self) -> dict:
        return {"backend": "sim", "stage": self.name, "seed": self.seed,
                "simulator": f"nanopos {__version__}"}

    @property
    def is_simulated(self) -> bool:
        return True

    def now(self) -> float:
        return self.plant.t

    def true_position(self) -> float:
        return self.plant.xs

    # ---- sensor ---------------------------------------------------------------------
    def _read_position_impl(self, n_avg: int) -> float:
        return self.sensor.block(self.plant.xs, self.plant.t, n_avg)[0]

    def _read_electrical_impl(self):
        return self.motor.current_A, self.motor.voltage_V

    # ---- the inner loop -------------------------------------------------------------
    def _advance(self, duration_s: float, force_N: float | None, voltage_V: float | None,
                 rec: Recorder | None, tick_s: float, settle: Settle | None = None,
                 block: int = 20) -> tuple[bool, float]:
        """Advance with constant force or voltage, recording each tick; with ``settle``, stop
        early once at rest.  Returns (rested, mean measured position of the last block)."""
        plant, motor = self.plant, self.motor
        if self._compiled_ticks():
            lim = self.limits
            volts = None if voltage_V is None else (
                float(voltage_V), *p_loop_kernel.motor_arrays(motor, self._emf_stiff))
            status, rows, last_mean = p_loop_kernel.drive_ticks(
                plant, self.sensor, motor.p, 0.0 if volts else force_N, duration_s, tick_s,
                self.deadline_s, lim.travel_min_m, lim.travel_max_m, block, settle, volts)
            if (rows.shape[1] or status == TRAVEL) and volts is not None:
                motor.current_A, motor.voltage_V, self._force = map(float, volts[2])
            elif rows.shape[1] or status == TRAVEL:
                # the amplifier as set before the last step of the last tick
                motor.force_mode(force_N, plant.v_last_step_start)
                self._force = force_N
            self._ended(status, rows, rec)
            return status == RESTED, last_mean
        t_end = plant.t + duration_s
        means: list[tuple[float, float]] = []
        rested = False
        last_mean = float("nan")
        while t_end - plant.t > 1e-12:
            if plant.t >= self.deadline_s:
                self._abort()
                break
            t_tick = min(t_end, plant.t + tick_s)
            if voltage_V is None:
                lim = self.limits
                left = plant.advance_within(force_N, t_tick - plant.t, lim.travel_min_m,
                                            lim.travel_max_m)
                # the amplifier's voltage at the start of the tick's last step, as if it
                # were set before each step
                motor.force_mode(force_N, plant.v_last_step_start)
                self._force = force_N
                if left:
                    self._check_travel()
            else:
                self._voltage_tick(voltage_V, t_tick)
            last_mean, last = self.sensor.block(plant.xs, plant.t, block)
            if rec is not None:
                rec.add(plant.t, last, plant.xs, self._force, motor.current_A,
                        motor.voltage_V)
            if settle is not None:
                means.append((plant.t, last_mean))
                t0 = plant.t - settle.window_s
                while len(means) > 1 and means[1][0] <= t0 + 1e-9:
                    means.pop(0)
                if means[0][0] <= t0 + 1e-9 and plant.mode == "stick":
                    vals = [m for _, m in means]
                    if max(vals) - min(vals) <= settle.tol_m:
                        rested = True
                        break
        return rested, last_mean

    def _compiled_ticks(self) -> bool:
        """The tick loop compiled: a compiled plant, a sensor without drift, and quantised
        (the block means are then exact sums) or noiseless readings."""
        sp = self.sensor.p
        return p_loop_kernel is not None and isinstance(self.plant, CompiledPlant) and \
            self.sensor.drift_fn is None and (sp.resolution_m > 0 or sp.noise_rms_m <= 0)

    def _voltage_tick(self, voltage_V: float, t_tick: float) -> None:
        """Hold a voltage until t_tick in steps of at most 1 ms: the motor's current
        (``voltage_mode``) or, where the back-EMF is stiff, its quasi-static force with the
        EMF damping in the plant; compiled where the plant is (p_loop_kernel.voltage_ticks)."""
        plant, motor, lim = self.plant, self.motor, self.limits
        if p_loop_kernel is not None and isinstance(plant, CompiledPlant):
            left, self._force = p_loop_kernel.hold_voltage_tick(
                plant, motor, voltage_V, t_tick, lim.travel_min_m, lim.travel_max_m,
                self._emf_stiff)
            if left:
                self._check_travel()
            return
        while t_tick - plant.t > 1e-12:
            dt = t_tick - plant.t
            if self._emf_stiff:
                f0 = motor.quasi_static(voltage_V, plant.v)
                c_emf = motor.p.emf_damping_Ns_per_m
                plant.step(f0, min(dt, 1e-3), extra_damping=c_emf)
                motor.quasi_static(voltage_V, plant.v)
                self._force = f0 - c_emf * plant.v
            else:
                dt = min(dt, 1e-3)
                f = motor.voltage_mode(voltage_V, plant.v, dt)
                plant.step(f, dt)
                self._force = f
            self._check_travel()

    def _capture(self, duration_s: float, force_N: float, rec: Recorder, dt_s: float) -> None:
        """A force held with captures finer than FINE_CAPTURE_S (the predict rule's 1 kHz
        watch): the plant takes its own steps (exact within each, see physics/plant.py) and
        the captures inside a step read the step's trajectory, a cubic Hermite through its
        end points and velocities (on the paper stage's spring-back, 3.8 s period, a 0.2 s
        step's interpolation error is 1e-3 nm); one vectorised sensor draw for them all."""
        plant, motor, lim = self.plant, self.motor, self.limits
        t_start = plant.t
        n = max(1, int(round(duration_s / dt_s)))
        rows = np.empty((6, n))
        if drive_loops is not None and isinstance(plant, CompiledPlant) and \
                self.sensor.drift_fn is None:       # one compiled call, the same numbers
            sensor = self.sensor
            buf, bi = sensor.noise_buffer()
            done, status, read = drive_loops.capture_rows(
                *plant.kernel_state(), float(force_N), t_start, float(dt_s),
                float(duration_s), self.deadline_s, lim.travel_min_m, lim.travel_max_m, buf,
                bi, sensor.p.noise_rms_m > 0, sensor.p.resolution_m, rows)
            rows = rows[:, :done]
            if read and sensor.p.noise_rms_m > 0:
                sensor.used(bi + done)
        else:
            rows[0] = t_start + dt_s * np.arange(1, n + 1)
            rows[0, -1] = t_start + duration_s
            done, status = plant.capture(force_N, rows[0], rows[2], 0, self.deadline_s,
                                         lim.travel_min_m, lim.travel_max_m)
            rows, read = rows[:, :done], False
        if not read:
            rows[1] = self.sensor.measure(rows[2], rows[0])
        # the amplifier's current and voltage as set before the last step
        motor.force_mode(force_N, plant.v_last_step_start)
        self._force = force_N
        if status == 1:
            self._abort()
        elif status == 2:
            self._check_travel()
        rows[3], rows[4], rows[5] = self._force, motor.current_A, motor.voltage_V
        rec.extend(rows)

    def _check_travel(self) -> None:
        x = self.plant.xs
        lim = self.limits
        if x < lim.travel_min_m or x > lim.travel_max_m:
            self._drive_off()
            raise LimitError(f"stage reached the travel limit at {x * 1e3:.6g} mm; drive stopped")

    # ---- operations -----------------------------------------------------------------
    def _abort(self) -> None:
        self._aborted = True
        self._drive_off()

    def _reason(self, rested: bool | None) -> str:
        if self._aborted:
            return "aborted"
        return "done" if rested is None else ("rested" if rested else "timeout")

    def _start_op(self) -> Recorder:
        self._aborted = False
        return Recorder()

    def _pulse_impl(self, force_N, width_s, settle) -> OpResult:
        rec = self._start_op()
        x0 = self._read_position_impl(20)
        self._advance(width_s, force_N, None, rec, tick_s=min(5e-3, width_s))
        self._force = 0.0
        self.motor.force_mode(0.0, self.plant.v)
        rested = None
        if settle is not None and not self._aborted:
            rested, _ = self._advance(settle.timeout_s, 0.0, None, rec, tick_s=0.2,
                                      settle=settle)
        x1 = self._read_position_impl(20)
        return OpResult(rec.arrays(), rested is not False, x0, x1,
                        {"force_N": force_N, "width_s": width_s}, self._reason(rested))

    def _p_move_impl(self, target_m, gain, max_force, settle, timeout_s, rate_Hz,
                     damping=0.0, brake=None) -> OpResult:
        rec = self._start_op()
        plant, lim = self.plant, self.limits
        x0 = self._read_position_impl(20)
        loop = PLoop(target_m, gain, max_force, plant.t + timeout_s, self.deadline_s, rate_Hz,
                     damping, brake, settle.window_s, settle.tol_m,
                     settle.tol_m + 8 * self.sensor.p.noise_rms_m + 2 * self.resolution_m,
                     lim.travel_min_m, lim.travel_max_m)
        if p_loop_kernel is not None and isinstance(plant, CompiledPlant) and \
                self.sensor.drift_fn is None:
            d = self.motor.p
            cfg = loop.kernel_cfg(self.resolution_m, self.sensor.p.noise_rms_m > 0,
                                  d.force_per_amp_N_per_A, d.resistance_ohm,
                                  d.emf_constant_Vs_per_rad * d.G_rad_per_m)
            status, rows = p_loop_kernel.drive(plant, self.sensor, cfg,
                                               int(timeout_s * rate_Hz) + 2)
            rec.extend(rows)
        else:
            status = run_python(loop, plant, self.motor, self.sensor, rec)
        if status == DEADLINE:
            self._abort()
        elif status == TRAVEL:
            self._check_travel()
        self._drive_off()
        x1 = self._read_position_impl(20)
        rested = status == RESTED
        return OpResult(rec.arrays(), rested, x0, x1, {"target_m": target_m},
                        self._reason(rested))

    def _hold_impl(self, force_N, voltage_V, duration_s, record_dt_s) -> OpResult:
        rec = self._start_op()
        x0 = self._read_position_impl(HOLD_READS)
        if voltage_V is None and record_dt_s < FINE_CAPTURE_S and \
                self.plant.p.effects.backlash is None:
            self._capture(duration_s, force_N, rec, record_dt_s)
        else:
            self._advance(duration_s, force_N, voltage_V, rec, tick_s=record_dt_s)
        x1 = self._read_position_impl(HOLD_READS)
        return OpResult(rec.arrays(), True, x0, x1, reason=self._reason(None))

    def compiled_loops(self, record_dt_s: float) -> bool:
        """True where ``hold_loop`` runs compiled: a compiled plant without backlash, a
        sensor without drift (with noise, quantised), captures finer than FINE_CAPTURE_S and
        no emulated device's deadline."""
        plant, s = self.plant, self.sensor
        if drive_loops is None or not isinstance(plant, CompiledPlant) or \
                s.drift_fn is not None or plant.p.effects.backlash is not None or \
                record_dt_s >= FINE_CAPTURE_S or \
                (s.p.noise_rms_m > 0 and s.p.resolution_m <= 0) or self.deadline_s != math.inf:
            return False
        return True

    def hold_loop(self, record_dt_s: float, loop, *args):
        """A compiled loop of no-drive holds captured every ``record_dt_s`` (as ``hold_force``
        does them, with HOLD_READS block reads before and after each), run on this plant and
        sensor: ``loop(*state, *args)``, the state being the plant's kernel arrays, the travel
        limits, the sensor's noise stream and its state (``Interferometer.ahead``, updated by
        the loop), the noise flag, the resolution, HOLD_READS and the motor's force per amp,
        resistance and back-EMF per speed.  The loop returns (its status: 0 or TRAVEL, ...);
        the rest of it is returned.  None where
        the Python holds would not take the compiled capture (a drift, a backlash, a coarse
        capture, noise without a quantiser, an emulated device's deadline): the caller holds
        in Python."""
        if not self.compiled_loops(record_dt_s):
            return None
        plant, s = self.plant, self.sensor
        noisy = s.p.noise_rms_m > 0
        noise, state = s.ahead(0)
        d, lim = self.motor.p, self.limits
        status, *out = loop(*plant.kernel_state(), lim.travel_min_m, lim.travel_max_m, noise,
                            state, noisy, s.p.resolution_m, HOLD_READS,
                            d.force_per_amp_N_per_A, d.resistance_ohm,
                            d.emf_constant_Vs_per_rad * d.G_rad_per_m, *args)
        s.used_ahead(state)
        self._aborted = False
        self.motor.force_mode(0.0, plant.v_last_step_start)
        self._force = 0.0
        if status == TRAVEL:
            self._check_travel()
        return out

    def run_loop(self, record_dt_s: float, ahead: int, loop, *args):
        """A compiled loop of this stage's operations (procedures/position_kernel.py): run
        on copies of the plant's state with the sensor's noise drawn ``ahead`` buffers ahead,
        ``loop(S, z, <the plant's other kernel arrays>, noise, noise state, *args)``; where it
        returns 0 its state becomes the stage's, else (a reason it declined) nothing changed.
        None where the stage's operations would not run compiled (as ``hold_loop``, and the
        tick loop compiled)."""
        if not self.compiled_loops(record_dt_s) or not self._compiled_ticks():
            return None
        state = self.plant.kernel_state()
        S, z = state[0].copy(), state[1].copy()
        noise, N = self.sensor.ahead(ahead)
        reason = loop(S, z, *state[2:], noise, N, *args)
        if reason == 0:
            state[0][:], state[1][:] = S, z
            self.sensor.used_ahead(N)
            self._aborted = False
        return reason

    def loop_constants(self) -> dict:
        """What a compiled loop of this stage's operations needs to know of it (SI)."""
        d, lim, s = self.motor.p, self.limits, self.sensor.p
        return {"lo_m": lim.travel_min_m, "hi_m": lim.travel_max_m,
                "max_force_N": lim.max_force_N, "min_width_s": lim.min_width_s,
                "max_width_s": lim.max_width_s, "resolution_m": s.resolution_m,
                "noisy": s.noise_rms_m > 0, "noise_rms_m": s.noise_rms_m,
                "force_per_amp": d.force_per_amp_N_per_A, "resistance_ohm": d.resistance_ohm,
                "ke_g": d.emf_constant_Vs_per_rad * d.G_rad_per_m, "reads": HOLD_READS}

    def drive_off_at(self, velocity_m_per_s: float) -> None:
        """The amplifier as a compiled loop left it: no force, at this speed."""
        self._force = 0.0
        self.motor.force_mode(0.0, velocity_m_per_s)

    def _settle_impl(self, settle) -> OpResult:
        rec = self._start_op()
        x0 = self._read_position_impl(20)
        rested, _ = self._advance(settle.timeout_s, 0.0, None, rec, tick_s=0.2, settle=settle)
        x1 = self._read_position_impl(20)
        return OpResult(rec.arrays(), rested, x0, x1, reason=self._reason(rested))

    def _ended(self, status: int, rows: np.ndarray, rec: Recorder | None) -> None:
        """A compiled loop's records kept, and its end taken as the Python loop takes it:
        past the deadline the operation is aborted, past the travel the check raises."""
        if rec is not None:
            rec.extend(rows)
        if status == DEADLINE:
            self._abort()
        elif status == TRAVEL:
            self._check_travel()

    def truth(self) -> dict:
        p = self.plant
        return {"friction_factor": p.friction_factor(p.x, p.t),
                "micro_factor": p.micro_factor(p.xs, p.t), "position_m": p.xs}

    def _drive_off(self) -> None:
        self._force = 0.0
        self.motor.force_mode(0.0, self.plant.v)

    def _stop_impl(self) -> StopResult:
        """Drive off; if the slide still slides, let it come to a stop (at most
        STOP_TIMEOUT_S of stage time); then report where it is."""
        self._drive_off()
        t_end = self.plant.t + STOP_TIMEOUT_S
        while self.plant.mode != "stick" and self.plant.t < t_end:
            self.plant.step(0.0, 1e-3)
        return StopResult(self._force, self.plant.mode == "stick", self.plant.xs)
