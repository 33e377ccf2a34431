"""Stage profiles: what a stage is (mass, friction, pre-sliding, drive, sensor, limits, declared
and undeclared effects), as closed pydantic models in SI units."""

from __future__ import annotations

from typing import Annotated, Literal

from pydantic import Field, model_validator

from nanopos_cli.config.quantities import (
    Closed,
    Damping,
    Drift,
    EmfConstant,
    Force,
    Fraction,
    Frequency,
    Inductance,
    Length,
    Mass,
    PerLength,
    Rate,
    Resistance,
    Stiffness,
    Time,
    TorqueConstant,
    Velocity,
    Voltage,
    quantity,
)


class FrictionSpec(Closed):
    static: Force = Field(gt=0)
    coulomb: Force = Field(gt=0)
    viscous: Damping = Field(ge=0)
    stribeck_velocity: Velocity | None = Field(default=None, gt=0)
    stribeck_exponent: float = Field(default=2.0, gt=0)


class PreslidingSpec(Closed):
    k1: Stiffness = Field(gt=0)
    k2: Stiffness = Field(ge=0)
    beta: PerLength = Field(gt=0)
    n: float = Field(gt=0)
    lambda_: Length = Field(alias="lambda", ge=0)
    alpha: Rate = Field(ge=0)
    damping: Damping = Field(ge=0)
    slide_friction: Force = Field(gt=0)
    slide_mass: Mass = Field(default=1.0, gt=0)
    elements: int = Field(default=24, ge=4, le=400)


class ScatterSpec(Closed):
    macro: Fraction = Field(default=0.0, ge=0, lt=1)
    micro: Fraction = Field(default=0.0, ge=0, lt=1)


class DriveSpec(Closed):
    resistance: Resistance = Field(gt=0)
    inductance: Inductance = Field(ge=0)
    torque_constant: TorqueConstant = Field(gt=0)
    emf_constant: EmfConstant = Field(gt=0)
    gear_ratio: float = Field(gt=0)
    lead: Length = Field(gt=0)
    efficiency: Fraction = Field(default=1.0, gt=0, le=1)
    max_voltage: Voltage = Field(default=24.0, gt=0)


class SensorSpec(Closed):
    resolution: Length = Field(default=10e-9, ge=0)
    noise_rms: Length = Field(default=3e-9, ge=0)
    sample_rate: Frequency = Field(default=1000.0, gt=0)


class LimitsSpec(Closed):
    travel_min: Length
    travel_max: Length
    max_force: Force = Field(gt=0)
    min_width: Time = Field(default=1e-3, gt=0)
    max_width: Time = Field(default=2.0, gt=0)


class PositionPeriodicSpec(Closed):
    amplitude: Fraction = Field(gt=0, lt=1)
    period: Length = Field(gt=0)
    phase: float = 0.0


def _check_knots(knots: list, values: list, name: str, values_name: str = "factors") -> None:
    """A knotted function's knots increase and carry one value each."""
    if len(knots) != len(values):
        raise ValueError(f"{name} and {values_name} must have the same length")
    if any(b <= a for a, b in zip(knots, knots[1:])):
        raise ValueError(f"{name} must increase")


def _check_factors(factors: list, knots: list) -> None:
    if any(not (0 < f < 10) for f in factors):
        raise ValueError("factors must be between 0 and 10")
    from nanopos_cli.physics.interpolation import Spline
    low = Spline(knots, factors).minimum()
    if low <= 0:
        raise ValueError(f"the spline through the factors dips to {low:.3g} between knots "
                         "(it must stay above 0): smooth the factors or add knots")


class FrictionMapSpec(Closed):
    """Friction factor against position (a natural cubic spline through knots): what diagnose
    writes as a data-driven effect, or a test world's friction along the travel."""
    positions: list[Length] = Field(min_length=2)
    factors: list[float] = Field(min_length=2)

    @model_validator(mode="after")
    def _knots(self):
        _check_knots(self.positions, self.factors, "positions")
        _check_factors(self.factors, self.positions)
        return self


class FrictionDriftSpec(Closed):
    """Friction factor against time (a natural cubic spline through knots, seconds on the
    stage's clock from the start of the world or of the record): what diagnose writes when
    friction changed during a record, or a test world's drifting friction."""
    times: list[Time] = Field(min_length=2)
    factors: list[float] = Field(min_length=2)

    @model_validator(mode="after")
    def _knots(self):
        _check_knots(self.times, self.factors, "times")
        _check_factors(self.factors, self.times)
        return self


class ViscousMapSpec(FrictionMapSpec):
    """Viscous friction factor against position (a natural cubic spline through knots): the
    viscous coefficient times the factor where the stage is (a lubricant's film along the
    guide, a screw's drag along the nut's travel).  What diagnose writes as a data-driven
    viscous effect, or a test world's."""


class ViscousDriftSpec(FrictionDriftSpec):
    """Viscous friction factor against time (a natural cubic spline through knots, seconds on
    the stage's clock): a lubricant warming up.  What diagnose writes when the viscous
    friction changed during a record (bound to that record's clock)."""


class ForceMapSpec(Closed):
    """The force on the stage against position (a natural cubic spline through knots, N;
    positive pushes towards larger positions): what diagnose writes as a data-driven
    conservative force, or a test world's."""
    positions: list[Length] = Field(min_length=2)
    forces: list[Force] = Field(min_length=2)

    @model_validator(mode="after")
    def _knots(self):
        _check_knots(self.positions, self.forces, "positions", "forces")
        return self


class CoggingSpec(Closed):
    amplitude: Force = Field(gt=0)
    period: Length = Field(gt=0)
    phase: float = 0.0


class PreloadSpringSpec(Closed):
    stiffness: Stiffness = Field(gt=0)
    rest_position: Length = 0.0


class BacklashSpec(Closed):
    gap: Length = Field(gt=0)


class StribeckRiseSpec(Closed):
    extra: Force = Field(gt=0)
    velocity: Velocity = Field(gt=0)


class DwellStictionSpec(Closed):
    """Static friction rising with the dwell at rest: saturating F_s + extra t / (t + tau) or
    log F_s + extra log10(1 + t / tau) (extra per decade); ``reversal``: more to break away
    against the previous slide's direction."""
    extra: Force = Field(gt=0)
    time_constant: Time = Field(gt=0)
    law: Literal["saturating", "log"] = "saturating"
    reversal: Force = Field(default=0.0, ge=0)


class ThermalDriftSpec(Closed):
    rate: Drift
    time_constant: Time | None = Field(default=None, gt=0)


class UndeclaredSpec(Closed):
    position_periodic: PositionPeriodicSpec | None = None
    friction_map: FrictionMapSpec | None = None
    friction_drift: FrictionDriftSpec | None = None
    viscous_map: ViscousMapSpec | None = None
    viscous_drift: ViscousDriftSpec | None = None
    force_map: ForceMapSpec | None = None
    cogging: CoggingSpec | None = None
    preload_spring: PreloadSpringSpec | None = None
    backlash: BacklashSpec | None = None
    stribeck_rise: StribeckRiseSpec | None = None
    thermal_drift: ThermalDriftSpec | None = None
    dwell_stiction: DwellStictionSpec | None = None


class PulseModelSpec(Closed):
    """What a sweep (or identify) learned about single pulses; seeds the positioning controller."""
    b: Annotated[float, quantity("acceleration")] = Field(gt=0)
    b_scatter: Fraction = Field(default=0.0, ge=0)
    amplitude: Force = Field(gt=0)
    fit_max_width: Time | None = Field(default=None, gt=0)


class StageProfile(Closed):
    name: str = "inline"
    description: str = ""
    mass: Mass = Field(gt=0)
    friction: FrictionSpec
    presliding: PreslidingSpec | None = None
    scatter: ScatterSpec = ScatterSpec()
    drive: DriveSpec
    sensor: SensorSpec = SensorSpec()
    limits: LimitsSpec
    # effects the simulator has and the model does not know (diagnose must find them) ...
    undeclared: UndeclaredSpec = UndeclaredSpec()
    # ... and effects that are part of the model: simulated, and used by the controllers
    # (diagnose writes what it found here)
    effects: UndeclaredSpec = UndeclaredSpec()
    pulse_model: PulseModelSpec | None = None

    @model_validator(mode="after")
    def _effects_once(self):
        both = [k for k in UndeclaredSpec.model_fields
                if getattr(self.undeclared, k) is not None and getattr(self.effects, k) is not None]
        if both:
            raise ValueError(f"{both[0]} is both declared (effects) and undeclared; keep one")
        return self


class DraftProfile(StageProfile):
    """What a lab knows of a stage before measuring it (``nanopos commission`` reads it): the
    mass and drive train, the sensor, the travel and force limits.  Friction, pre-sliding and
    the pulse model are what commissioning measures; values given here are kept as "given"."""
    friction: FrictionSpec | None = None
