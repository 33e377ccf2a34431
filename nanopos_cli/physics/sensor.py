"""Laser interferometer: resolution (quantisation step), white noise, optional drift.

The noise comes from the simulator's numpy Generator, drawn per reading, per block of readings,
or (``noise``) for a whole operation that the simulator's compiled loops read
(backends/sim_loops.py): a seed gives one stream.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

# the sensor as the compiled loops read it: noise rms, resolution (0: none), and the drift of
# physics/effects.ThermalDrift (its rate, and its time constant, 0 for a linear drift)
RECORD = np.dtype([("noise_m", np.float64), ("resolution_m", np.float64),
                   ("drift_m_per_s", np.float64), ("drift_tau_s", np.float64)])


@dataclass(frozen=True)
class SensorParams:
    resolution_m: float = 10e-9
    noise_rms_m: float = 3e-9
    sample_rate_Hz: float = 1000.0


class Interferometer:
    """Readings of a true position at time t (the drift depends on t)."""

    def __init__(self, params: SensorParams, rng: np.random.Generator, drift=None):
        self.p = params
        self.rng = rng
        self.drift = drift              # a physics/effects.ThermalDrift, or None
        rate, tau = (drift.rate_m_per_s, drift.time_constant_s or 0.0) if drift else (0.0, 0.0)
        self.records = np.array([(params.noise_rms_m, params.resolution_m, rate, tau)],
                                RECORD)           # one record, as the compiled loops take it

    def noise(self, n: int) -> np.ndarray:
        """The noise of n readings (none where the sensor has no noise)."""
        if self.p.noise_rms_m <= 0:
            return np.zeros(0)
        return self.rng.standard_normal(n) * self.p.noise_rms_m

    def _quantised(self, x):
        q = self.p.resolution_m
        return np.rint(x / q) * q if q > 0 else x

    def _offset(self, t):
        return 0.0 if self.drift is None else self.drift.offset(t)

    def scalar(self, true_m: float, t_s: float) -> float:
        """One reading of a true position at time t."""
        x = true_m + float(self._offset(t_s))
        if self.p.noise_rms_m > 0:
            x += self.p.noise_rms_m * self.rng.standard_normal()
        return float(self._quantised(x))

    def block(self, true_m: float, t_s: float, n: int) -> tuple[float, float]:
        """(mean, last) of n consecutive readings of a position that is still over the block."""
        x = true_m + float(self._offset(t_s))
        if self.p.noise_rms_m > 0:
            x = x + self.noise(n)
        else:
            x = np.full(n, x)
        x = self._quantised(x)
        return float(x.sum()) / n, float(x[-1])

    def measure(self, true_m: np.ndarray, t_s: np.ndarray) -> np.ndarray:
        """Measured positions for true positions at times t (arrays of equal length)."""
        x = np.asarray(true_m, dtype=float) + self._offset(np.asarray(t_s, dtype=float))
        if self.p.noise_rms_m > 0:
            x = x + self.p.noise_rms_m * self.rng.standard_normal(np.size(x))
        return self._quantised(x)
