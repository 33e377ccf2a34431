"""Excitations for tracking: back-and-forth moves at plateau speeds, as a sampled reference.

``emps_reference`` has the shape of the EMPS excitation (0 to 0.24 m and back, velocity
plateaus of 0.042, 0.083 and 0.125 m/s, smooth accelerations).  A device generates the same
samples from the same parameters, so a tracking run sends parameters, not 60 000 points.
"""

from __future__ import annotations

import numpy as np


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


def sampled(excitation, rate_Hz: float) -> np.ndarray:
    """The reference of a resolved excitation (config ExcitationSpec: start, span, speeds,
    acceleration, dwell, repeats, hold) sampled at ``rate_Hz``: docs/protocol.md, Track."""
    e = excitation
    return e.start + emps_reference(rate_Hz, e.span, tuple(e.speeds), e.acceleration, e.dwell,
                                    e.repeats, e.hold)
