"""Macro friction of the drive train, referred to the slide axis (paper eq. 1, docs/physics.md 2, 5).

Static friction F_s holds the stage at rest; while sliding the friction is Coulomb F_c plus
viscous c v, with an optional Stribeck term that makes sliding friction rise from F_c towards
F_s as the speed falls:  F_f(v) = [F_c + (F_s - F_c) exp(-|v / v_s|^delta)] sgn(v) + c v.
"""

from __future__ import annotations

import math
from dataclasses import dataclass


@dataclass(frozen=True)
class MacroFriction:
    static_N: float
    coulomb_N: float
    viscous_Ns_per_m: float
    stribeck_velocity_m_per_s: float | None = None
    stribeck_exponent: float = 2.0

    def sliding_level(self, speed_m_per_s: float) -> float:
        """Magnitude of the velocity-weakening part (Coulomb plus Stribeck) at |v|, N."""
        if self.stribeck_velocity_m_per_s:
            r = abs(speed_m_per_s) / self.stribeck_velocity_m_per_s
            return self.coulomb_N + (self.static_N - self.coulomb_N) * math.exp(
                -r ** self.stribeck_exponent)
        return self.coulomb_N

    def force(self, velocity_m_per_s: float) -> float:
        """Steady sliding friction at velocity v, N (signed, opposes motion); 0 at v = 0."""
        if velocity_m_per_s == 0:
            return 0.0
        s = math.copysign(1.0, velocity_m_per_s)
        return s * self.sliding_level(velocity_m_per_s) + self.viscous_Ns_per_m * velocity_m_per_s
