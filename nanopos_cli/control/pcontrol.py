"""P control as the paper uses it: a constant proportional gain, I and D set to zero.

The law runs on the stage controller (the host sends the target, gain and force limit):
F = clip(K_p (x_target - x_measured), -F_max, F_max), until the stage rests.  A friction-
limited stage stalls with |e| < F_s / K_p: the steady error the pulses must remove.
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class PControl:
    gain_N_per_m: float
    max_force_N: float
    rate_Hz: float = 200.0
    timeout_s: float = 60.0
