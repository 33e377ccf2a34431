"""Reference trajectories and recorded motion logs (for identification and diagnosis).

``emps_reference``: the shape of the EMPS excitation (0 to 0.24 m and back, velocity plateaus
of 0.042, 0.083 and 0.125 m/s, smooth accelerations).  ``record_motion`` runs a reference on a
stage with the device's cascaded P-P loop and returns the log: time_s, position_m, force_N.
"""

from __future__ import annotations

import numpy as np

from nanopos_cli.backends.factory import open_stage
from nanopos_cli.specs import StageProfile


def emps_reference(rate_Hz: float = 1000.0, span_m: float = 0.24,
                   speeds=(0.042, 0.083, 0.125), accel: float = 1.0, dwell_s: float = 0.3,
                   repeats: int = 1, hold_s: float = 0.0) -> np.ndarray:
    """Back-and-forth moves over span_m at each plateau speed, trapezoidal velocity; then an
    optional hold at the start position."""
    dt = 1.0 / rate_Hz
    v_profile = []
    for _ in range(repeats):
        for vmax in speeds:
            for direction in (1.0, -1.0):
                t_acc = vmax / accel
                d_acc = 0.5 * accel * t_acc ** 2
                t_flat = max(span_m - 2 * d_acc, 0.0) / vmax
                n_acc, n_flat = int(round(t_acc / dt)), int(round(t_flat / dt))
                ramp = np.linspace(0, vmax, n_acc, endpoint=False)
                seg = np.concatenate([ramp, np.full(n_flat, vmax), ramp[::-1],
                                      np.zeros(int(round(dwell_s / dt)))])
                v_profile.append(direction * seg)
    v = np.concatenate([np.zeros(int(round(dwell_s / dt)))] + v_profile)
    x = np.cumsum(v) * dt
    # correct the small drift of the discrete integration so every cycle returns to zero
    x = x - np.linspace(0, x[-1], len(x))
    return np.concatenate([x, np.full(int(round(hold_s / dt)), x[-1])])


def reference_of(spec) -> np.ndarray:
    """The sampled reference of a TrackSpec's excitation."""
    e = spec.excitation
    return e.start + emps_reference(spec.rate, e.span, tuple(e.speeds), e.acceleration, e.dwell,
                                    e.repeats, e.hold)


def record_motion(profile: StageProfile, reference: np.ndarray, seed: int = 0,
                  rate_Hz: float = 1000.0, kp_per_s: float = 160.18,
                  kv_N_per_m_per_s: float = 243.45 * 35.15065, max_force_N: float | None = None,
                  backend: str = "sim") -> dict:
    """Track the reference (EMPS's loop gains by default) and return the motion log."""
    stage = open_stage(profile, backend, seed, start_m=float(reference[0]))
    op = stage.track(reference, rate_Hz, kp_per_s, kv_N_per_m_per_s,
                     max_force_N if max_force_N is not None else profile.limits.max_force)
    s = op.samples
    return {"time_s": s["time_s"] - s["time_s"][0], "position_m": s["position_m"],
            "force_N": s["force_N"], "reference_m": reference[:len(s["time_s"])]}
