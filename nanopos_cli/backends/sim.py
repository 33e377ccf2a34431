"""The simulator backend: the plant of physics/plant.py behind the Stage interface.

Virtual clock (the plant's own time), never sleeps; deterministic for a seed.  The sensor is
sampled at its rate between plant steps (positions interpolated within a step, which is exact
to far below the resolution at these speeds).  Every operation's inner loop is compiled
(backends/sim_loops.py, private to this module and sim_drives.py): the stage's Python only
configures a loop and keeps its records.
"""

from __future__ import annotations

import math

import numpy as np

from nanopos_cli import __version__
from nanopos_cli.backends import sim_loops as loops
from nanopos_cli.backends.base import OpResult, Settle, Stage, StopResult
from nanopos_cli.backends.recorder import Recorder
from nanopos_cli.backends.sim_drives import RampAndTrack
from nanopos_cli.config.limits import Limits
from nanopos_cli.errors import LimitError
from nanopos_cli.physics.motor import DriveParams, Motor
from nanopos_cli.physics.plant import Plant, PlantParams
from nanopos_cli.physics.sensor import Interferometer, SensorParams

HOLD_READS = 20           # a hold's position reads before and after: the mean of this many
STOP_TIMEOUT_S = 2.0      # a stop waits at most this long (stage time) for the slide to stick
P_VELOCITY_SPAN_S = 0.02  # the P loop's damping term: a difference of readings this far apart
FINE_CAPTURE_S = 0.01     # holds captured finer than this: plant steps, readings interpolated


class SimStage(RampAndTrack, Stage):
    def __init__(self, plant_params: PlantParams, drive: DriveParams, sensor: SensorParams,
                 limits: Limits, seed: int = 0, start_m: float = 0.0, name: str = "sim"):
        self.plant = Plant(plant_params, seed=seed, x0_m=start_m)
        self.motor = Motor(drive)
        d = drive
        # the motor as the compiled loops read it (voltage mode: see sim_loops._voltage_until)
        self._mota = loops.settings_array(
            loops.MOTOR, f_per_a=d.force_per_amp_N_per_A, r_ohm=d.resistance_ohm,
            ke_g=d.emf_constant_Vs_per_rad * d.G_rad_per_m, l_h=d.inductance_H,
            v_max=d.max_voltage_V, stiff=float(self.motor.stiff(plant_params.mass_kg)),
            c_emf=d.emf_damping_Ns_per_m)
        self.sensor = Interferometer(sensor, np.random.default_rng([seed, 0x5E45]),
                                     plant_params.effects.thermal_drift)
        self.limits = limits
        self.resolution_m = sensor.resolution_m
        self.seed = seed
        self.name = name
        self._force = 0.0
        # an emulated device aborts an operation at this stage time (the host's stop or the
        # watchdog); the operation then ends with reason "aborted" and the drive off
        self.deadline_s = math.inf
        self._aborted = False
        self.rest_means = np.empty(0)
        self._electric = loops.settings_array(loops.ELECTRIC, current=0.0, voltage=0.0,
                                              force=0.0)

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
        return loops.read_block(self.sensor.records, self.sensor.noise(n_avg), self.plant.xs,
                                self.plant.t, n_avg)

    def _read_electrical_impl(self):
        return self.motor.current_A, self.motor.voltage_V

    # ---- the inner loops ------------------------------------------------------------
    def _loop_args(self, readings: int) -> tuple:
        """The compiled loops' first arguments: the plant's state and tables (the state and
        the parameters as arrays of one record), the sensor's, and the noise of as many
        readings as the operation can take (drawn now)."""
        return (*self.plant.kernel_arrays(), self.sensor.records, self.sensor.noise(readings))

    def _advance(self, duration_s: float, force_N: float | None, voltage_V: float | None,
                 rec: Recorder | None, tick_s: float, settle: Settle | None = None,
                 block: int = 20) -> tuple[bool, float]:
        """Advance with constant force or voltage, recording each tick; with ``settle``, stop
        early once at rest.  Returns (rested, mean measured position of the last block)."""
        plant, motor, lim = self.plant, self.motor, self.limits
        volts = voltage_V is not None
        c = loops.settings_array(
            loops.TICKS, force=0.0 if volts else force_N, t_end=plant.t + duration_s,
            tick=tick_s, deadline=self.deadline_s, lo=lim.travel_min_m, hi=lim.travel_max_m,
            block=block, settle=settle is not None,
            window=settle.window_s if settle else 0.0, tol=settle.tol_m if settle else 0.0,
            voltage=volts, volts=voltage_V if volts else 0.0)
        el = self._electric            # the loop reads and leaves it only in voltage mode
        if volts:
            el[0] = (motor.current_A, motor.voltage_V, self._force)
        size = int(math.ceil(duration_s / tick_s)) + 4
        rows, means, last = np.empty((6, size)), np.empty(size), np.array([math.nan])
        pos = np.zeros(2, dtype=np.int64)
        # in parts of growing length where the stage may rest early, each with the noise of
        # its own ticks (drawn for a 30 s timeout, most of it would not be read); the parts
        # end on the ticks' grid, the first long enough for most rests (four windows)
        t0, t_final = plant.t, plant.t + duration_s
        part = size if settle is None else max(4, int(math.ceil(4 * settle.window_s / tick_s)))
        k = 0
        while True:
            k = min(k + part, size)
            c["t_end"] = min(t_final, t0 + k * tick_s)
            status, n = loops.ticks(*self._loop_args((k - int(pos[0]) + 2) * block), self._mota,
                                   el, c, rows, means, last, pos)
            if status != loops.TIMEOUT or t_final - plant.t <= 1e-12 or k >= size:
                break
            part *= 2
        if volts:
            e = el[0]
            motor.current_A, motor.voltage_V, self._force = (float(e["current"]),
                                                             float(e["voltage"]),
                                                             float(e["force"]))
        elif n or status == loops.TRAVEL:
            # the amplifier as set before the last step of the last tick
            motor.force_mode(force_N, plant.v_last_step_start)
            self._force = force_N
        if settle is not None:          # the block means the rest rule judged, row by row
            self.rest_means = means[:n].copy()
        self._ended(status, rows[:, :n], rec)
        return status == loops.RESTED, float(last[0])

    def _capture(self, duration_s: float, force_N: float, rec: Recorder,
                 dt_s: float) -> tuple[float, float]:
        """A hold captured finer than FINE_CAPTURE_S (the predict rule's 1 kHz watch), with its
        reads before and after: the plant takes its own steps (exact within each, see
        physics/plant.py) and the captures inside a step read the step's trajectory, a cubic
        Hermite through its end points and velocities (on the paper stage's spring-back, 3.8 s
        period, a 0.2 s step's interpolation error is 1e-3 nm).  Returns the mean readings
        before and after."""
        plant, motor, lim = self.plant, self.motor, self.limits
        n = max(1, int(round(duration_s / dt_s)))
        rows, ends = np.empty((6, n)), np.empty(2)
        done, status = loops.capture_rows(*self._loop_args(n + 2 * HOLD_READS), float(force_N),
                                          plant.t, float(dt_s), float(duration_s),
                                          self.deadline_s, lim.travel_min_m, lim.travel_max_m,
                                          HOLD_READS, rows, ends)
        rows = rows[:, :done]
        # the amplifier's current and voltage as set before the last step
        motor.force_mode(force_N, plant.v_last_step_start)
        self._force = force_N
        rows[3], rows[4], rows[5] = self._force, motor.current_A, motor.voltage_V
        rec.extend(rows)
        if status == 1:
            self._abort()
        elif status == 2:
            self._check_travel()
        return float(ends[0]), float(ends[1])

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
        self.rest_means = np.empty(0)     # (the last rows of a capture whose rest was watched)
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
        dt = 1.0 / rate_Hz
        n_window = max(2, int(round(settle.window_s / dt)))
        c = loops.settings_array(
            loops.PMOVE, target=target_m, gain=gain, max_f=max_force,
            t_end=plant.t + timeout_s, deadline=self.deadline_s, dt=dt, damping=damping,
            brake=brake is not None, decel=brake.decel_m_per_s2 if brake else 0.0,
            brake_gain=brake.gain_Ns_per_m if brake else 0.0,
            standoff=brake.standoff_m if brake else 0.0,
            lag=max(1, int(round(P_VELOCITY_SPAN_S / dt))), n_window=n_window,
            check_every=max(1, int(round(0.05 / dt))),
            record_every=max(1, int(round(0.01 / dt))), tol=settle.tol_m,
            # a window's spread: the tolerance, the noise's and the quantiser's
            spread_tol=settle.tol_m + 8 * self.sensor.p.noise_rms_m + 2 * self.resolution_m,
            lo=lim.travel_min_m, hi=lim.travel_max_m)
        steps = int(timeout_s * rate_Hz) + 2
        hist = np.empty(steps)
        rows = np.empty((6, steps // int(c[0]["record_every"]) + 2))
        status, n = loops.p_loop(*self._loop_args(steps), self._mota, c, hist, rows)
        rec.extend(rows[:, :n])
        if status == loops.DEADLINE:
            self._abort()
        elif status == loops.TRAVEL:
            self._check_travel()
        self._drive_off()
        x1 = self._read_position_impl(20)
        rested = status == loops.RESTED
        return OpResult(rec.arrays(), rested, x0, x1, {"target_m": target_m},
                        self._reason(rested))

    def _hold_impl(self, force_N, voltage_V, duration_s, record_dt_s) -> OpResult:
        rec = self._start_op()
        if voltage_V is None and record_dt_s < FINE_CAPTURE_S:
            x0, x1 = self._capture(duration_s, force_N, rec, record_dt_s)
        else:
            x0 = self._read_position_impl(HOLD_READS)
            self._advance(duration_s, force_N, voltage_V, rec, tick_s=record_dt_s)
            x1 = self._read_position_impl(HOLD_READS)
        return OpResult(rec.arrays(), True, x0, x1, reason=self._reason(None))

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
        if status == loops.DEADLINE:
            self._abort()
        elif status == loops.TRAVEL:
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
