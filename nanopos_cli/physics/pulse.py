"""Closed forms for one force pulse from rest on the macro model (paper eqs. 2 and 3).

A pulse of amplitude F (> F_s) and width t breaks the mass M away; after the pulse it coasts
against Coulomb friction F_c and viscous c until it sticks.  All arguments in SI.
"""

from __future__ import annotations

import math


def b_coefficient(force_N: float, mass_kg: float, coulomb_N: float) -> float:
    """b of eq. (2), m/s^2: X = b t^2 without damping. ``force_N`` is the amplitude (> 0)."""
    f = abs(force_N)
    return f * (f - coulomb_N) / (2.0 * mass_kg * coulomb_N)


def eq2_displacement(force_N: float, width_s: float, mass_kg: float, coulomb_N: float) -> float:
    """Eq. (2): total displacement (pulse plus coasting) without viscous damping, m (signed)."""
    return math.copysign(b_coefficient(force_N, mass_kg, coulomb_N) * width_s ** 2, force_N)


def eq3_displacement(force_N: float, width_s: float, mass_kg: float, coulomb_N: float,
                     viscous_Ns_per_m: float) -> float:
    """Eq. (3): exact total displacement with viscous damping, m (signed).

    X = F t / c - (M F_c / c^2) ln[(F / F_c)(e^{c t / M} - 1) + 1]
    """
    f, c = abs(force_N), viscous_Ns_per_m
    if c <= 0:
        return eq2_displacement(force_N, width_s, mass_kg, coulomb_N)
    a = c * width_s / mass_kg
    # ln((F/Fc)(e^a - 1) + 1) computed without overflow for large a
    if a < 30:
        log_term = math.log((f / coulomb_N) * math.expm1(a) + 1.0)
    else:
        log_term = a + math.log(f / coulomb_N) + math.log1p((1 - f / coulomb_N) * math.exp(-a)
                                                              / (f / coulomb_N))
    x = f * width_s / c - mass_kg * coulomb_N / c ** 2 * log_term
    return math.copysign(x, force_N)


def quadratic_departure_width(force_N: float, mass_kg: float, coulomb_N: float,
                              viscous_Ns_per_m: float, fraction: float,
                              t_hi: float = 10.0) -> float:
    """Width at which eq. (3) falls ``fraction`` below eq. (2) (e.g. 0.03 -> about 20 ms)."""
    def gap(t: float) -> float:
        return 1.0 - eq3_displacement(force_N, t, mass_kg, coulomb_N, viscous_Ns_per_m) / \
            eq2_displacement(force_N, t, mass_kg, coulomb_N) - fraction
    lo, hi = 1e-6, t_hi
    for _ in range(200):
        mid = math.sqrt(lo * hi)
        if gap(mid) > 0:
            hi = mid
        else:
            lo = mid
    return math.sqrt(lo * hi)
