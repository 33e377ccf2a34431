"""The simulator's P loop (the device's ``pmove``): every period read the position, apply the
P law (with the approach's damping and braking curve, backends/base.braked), advance the
plant one period; every 50 ms test the rest window (the means of its two halves within the
tolerance, its spread within the tolerance plus the noise).

``run_python`` is the reference and runs any plant; backends/p_loop_kernel.py is the same loop
compiled, for the compiled plant (physics/fast_plant.py) with a sensor without drift.
Both return a status and append the records (every 10 ms) to a recorder.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from nanopos_cli.backends.base import Brake, braked

TIMEOUT, RESTED, DEADLINE, TRAVEL, NEED_NOISE, NEED_SPACE = range(6)
P_VELOCITY_SPAN_S = 0.02  # the damping term's velocity: a difference of readings this far apart

# the compiled loop's configuration array
(C_TARGET, C_GAIN, C_MAX_F, C_T_END, C_DEADLINE, C_DT, C_DAMPING, C_BRAKE, C_DECEL,
 C_BRAKE_GAIN, C_STANDOFF, C_LAG, C_N_WINDOW, C_CHECK_EVERY, C_RECORD_EVERY, C_TOL,
 C_SPREAD_TOL, C_Q, C_F_PER_A, C_R, C_KE_G, C_LO, C_HI, C_NOISE) = range(24)
C_SIZE = 24


@dataclass
class PLoop:
    target_m: float
    gain: float
    max_force: float
    t_end_s: float
    deadline_s: float
    rate_Hz: float
    damping: float
    brake: Brake | None
    window_s: float
    tol_m: float            # the window's two half means
    spread_tol_m: float     # the window's spread
    lo_m: float             # the travel
    hi_m: float
    dt_s: float = field(init=False)
    n_window: int = field(init=False)
    check_every: int = field(init=False)
    record_every: int = field(init=False)
    lag: int = field(init=False)

    def __post_init__(self) -> None:
        dt = self.dt_s = 1.0 / self.rate_Hz
        self.n_window = max(2, int(round(self.window_s / dt)))
        self.check_every = max(1, int(round(0.05 / dt)))
        self.record_every = max(1, int(round(0.01 / dt)))
        self.lag = max(1, int(round(P_VELOCITY_SPAN_S / dt)))

    def kernel_cfg(self, resolution_m: float, noisy: bool, force_per_amp: float,
                   resistance_ohm: float, ke_g: float) -> np.ndarray:
        b = self.brake
        brake = (0.0, 0.0, 0.0, 0.0) if b is None else (
            1.0, b.decel_m_per_s2, b.gain_Ns_per_m, b.standoff_m)
        c = np.array([                   # in the order of C_*
            self.target_m, self.gain, self.max_force, self.t_end_s, self.deadline_s,
            self.dt_s, self.damping, *brake, self.lag, self.n_window, self.check_every,
            self.record_every, self.tol_m, self.spread_tol_m, resolution_m, force_per_amp,
            resistance_ohm, ke_g, self.lo_m, self.hi_m, float(noisy)], dtype=float)
        assert c.size == C_SIZE
        return c


def run_python(loop: PLoop, plant, motor, sensor, rec) -> int:
    """The loop on any plant; the status (TIMEOUT, RESTED, DEADLINE or TRAVEL)."""
    n_window, lag, dt = loop.n_window, loop.lag, loop.dt_s
    window: list[float] = []
    past: list[float] = []
    k = 0
    while plant.t < loop.t_end_s:
        if plant.t >= loop.deadline_s:
            return DEADLINE
        xm = sensor.scalar(plant.xs, plant.t)
        u = loop.gain * (loop.target_m - xm)
        if loop.damping > 0 or loop.brake is not None:
            past.append(xm)
            if len(past) > lag:
                v = (xm - past.pop(0)) / (lag * dt)
                # the approach only: near the target (|K e| within the force limit) the
                # law is the paper's P, which stalls once (damping there makes a stage
                # crawl towards the stall in stick-slip steps)
                if loop.damping > 0 and abs(u) > loop.max_force:
                    u -= loop.damping * v
                if loop.brake is not None:
                    u = braked(u, loop.target_m - xm, v, loop.brake)
        f = max(-loop.max_force, min(loop.max_force, u))
        motor.force_mode(f, plant.v)
        plant.advance(f, dt)
        if plant.xs < loop.lo_m or plant.xs > loop.hi_m:
            return TRAVEL
        k += 1
        if k % loop.record_every == 0:
            rec.add(plant.t, xm, plant.xs, f, motor.current_A, motor.voltage_V)
        window.append(xm)
        if len(window) > n_window:
            del window[:len(window) - n_window]
        if k % loop.check_every or plant.mode != "stick" or k < n_window:
            continue
        # single samples carry noise: compare the means of the window's two halves
        h = n_window // 2
        first, second = sum(window[:h]) / h, sum(window[h:]) / (n_window - h)
        if abs(second - first) <= loop.tol_m and \
                max(window) - min(window) <= loop.spread_tol_m:
            return RESTED
    return TIMEOUT
