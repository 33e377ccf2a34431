"""Effects a stage may have that identification models are not told about (docs/physics.md 6).

A stage profile switches them on under ``undeclared:``; ``diagnose`` must find them.
Each is a small pure function of state; the plant asks them for forces, friction factors,
slide offsets and sensor drift.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property

from nanopos_cli.physics.interpolation import Spline


@dataclass(frozen=True)
class PositionPeriodic:
    """Friction modulated with position: F_c, F_s times 1 + a cos(2 pi x / P + phi)."""
    amplitude: float            # fraction of the friction level
    period_m: float
    phase_rad: float = 0.0

    def friction_factor(self, x: float) -> float:
        return 1.0 + self.amplitude * math.cos(2 * math.pi * x / self.period_m + self.phase_rad)


@dataclass(frozen=True)
class _Knotted:
    """A friction factor, a natural cubic spline through knots (constant beyond the ends):
    smooth, as friction along a travel or over hours is, and linear in the knot values, so
    that ``diagnose`` fits the same numbers."""
    knots: tuple
    factors: tuple

    @cached_property
    def spline(self) -> Spline:
        return Spline(self.knots, self.factors)

    def friction_factor(self, u: float) -> float:
        return self.spline(u)

    @cached_property
    def min_factor(self) -> float:
        return min(self.spline.minimum(), min(self.factors))


class FrictionMap(_Knotted):
    """Friction that varies along the travel with no named form: F_c, F_s times a factor
    through knots in position (m), a natural cubic spline.  What ``diagnose`` fits from data
    when no named effect explains a position dependence."""

    @property
    def positions_m(self) -> tuple:
        return self.knots


class FrictionDrift(_Knotted):
    """Friction that changes with time with no named form (lubrication, temperature): F_c, F_s
    times a factor through knots in time, a natural cubic spline (s on the stage's clock, from
    the start of the world or record).  What ``diagnose`` fits when the residual is a function
    of time along the direction of motion."""

    @property
    def times_s(self) -> tuple:
        return self.knots


class ViscousMap(FrictionMap):
    """Viscous friction that varies along the travel: F_v times a factor through knots in
    position (m), a natural cubic spline."""


class ViscousDrift(FrictionDrift):
    """Viscous friction that changes with time: F_v times a factor through knots in time (s on
    the stage's clock), a natural cubic spline."""


@dataclass(frozen=True)
class ForceMap:
    """A conservative force along the travel with no named form (a cable's drag, gravity on a
    tilted axis, a magnet): the force on the stage through knots in position (m), N, a natural
    cubic spline, constant beyond the ends.  What ``diagnose`` fits when the residual is a
    function of position that does not change sign with the motion."""
    positions_m: tuple
    forces_N: tuple

    @cached_property
    def spline(self) -> Spline:
        return Spline(self.positions_m, self.forces_N)

    def force(self, x: float) -> float:
        return self.spline(x)


@dataclass(frozen=True)
class Cogging:
    """A conservative, sign-independent force periodic in motor angle: -A sin(2 pi x / P + phi)."""
    amplitude_N: float
    period_m: float
    phase_rad: float = 0.0

    def force(self, x: float) -> float:
        return -self.amplitude_N * math.sin(2 * math.pi * x / self.period_m + self.phase_rad)


@dataclass(frozen=True)
class PreloadSpring:
    """The paper's backlash-compensating spring: F = -k (x - x0)."""
    stiffness_N_per_m: float
    rest_position_m: float = 0.0

    def force(self, x: float) -> float:
        return -self.stiffness_N_per_m * (x - self.rest_position_m)


@dataclass(frozen=True)
class Backlash:
    """Lost motion between drive and slide: the slide moves only when the gap is taken up."""
    gap_m: float


@dataclass(frozen=True)
class StribeckRise:
    """Extra friction at low speed the declared model lacks: + dF exp(-(|v|/v_s)^2)."""
    extra_N: float
    velocity_m_per_s: float

    def level(self, speed: float) -> float:
        return self.extra_N * math.exp(-(abs(speed) / self.velocity_m_per_s) ** 2)


@dataclass(frozen=True)
class DwellStiction:
    """Static friction that rises with the time at rest before a start (docs/diagnosis.md 1.1).

    saturating (Armstrong-Helouvry's t / (t + gamma)): F_s + extra t_d / (t_d + tau);
    log (Dieterich, with a short-time cutoff): F_s + extra log10(1 + t_d / tau), ``extra`` per
    decade.  ``reversal_N``: breakaway against the previous motion needs this much more (a
    stand-in for frictional memory of the last slide: none of the sources gives a stage law)."""
    extra_N: float
    time_constant_s: float
    law: str = "saturating"
    reversal_N: float = 0.0

    def extra(self, dwell_s: float, reversed_: bool = False) -> float:
        d = max(dwell_s, 0.0)
        if self.law == "log":
            rise = self.extra_N * math.log10(1.0 + d / self.time_constant_s)
        else:
            rise = self.extra_N * d / (d + self.time_constant_s)
        return rise + (self.reversal_N if reversed_ else 0.0)


@dataclass(frozen=True)
class ThermalDrift:
    """Drift of the reading (metrology loop): rate, optionally saturating with time constant."""
    rate_m_per_s: float
    time_constant_s: float | None = None

    def offset(self, t):
        import numpy as np
        t = np.asarray(t, dtype=float)
        if self.time_constant_s:
            return self.rate_m_per_s * self.time_constant_s * -np.expm1(-t / self.time_constant_s)
        return self.rate_m_per_s * t


@dataclass(frozen=True)
class Effects:
    position_periodic: PositionPeriodic | None = None
    friction_map: FrictionMap | None = None
    friction_drift: FrictionDrift | None = None
    viscous_map: ViscousMap | None = None
    viscous_drift: ViscousDrift | None = None
    force_map: ForceMap | None = None
    cogging: Cogging | None = None
    preload_spring: PreloadSpring | None = None
    backlash: Backlash | None = None
    stribeck_rise: StribeckRise | None = None
    thermal_drift: ThermalDrift | None = None
    dwell_stiction: DwellStiction | None = None

    def names(self) -> list[str]:
        return [k for k, v in self.__dict__.items() if v is not None]
