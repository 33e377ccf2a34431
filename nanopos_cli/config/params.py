"""A stage profile converted to the physics models' parameters (plant, drive, sensor, effects)
and to the stage's limits: what both the simulator and the controllers need."""

from __future__ import annotations

from nanopos_cli.config.limits import Limits
from nanopos_cli.config.profile import StageProfile
from nanopos_cli.physics import effects as fx
from nanopos_cli.physics.friction import MacroFriction
from nanopos_cli.physics.motor import DriveParams
from nanopos_cli.physics.plant import PlantParams
from nanopos_cli.physics.presliding import PreslidingParams


def effects_of(profile: StageProfile, declared_only: bool = False) -> fx.Effects:
    """The effects the simulator runs (declared and undeclared), or only those the model
    declares (what a controller may know)."""
    from nanopos_cli.config.profile import UndeclaredSpec
    merged = {k: getattr(profile.effects, k) if getattr(profile.effects, k) is not None
              else (None if declared_only else getattr(profile.undeclared, k))
              for k in UndeclaredSpec.model_fields}
    u = UndeclaredSpec.model_construct(**merged)
    return fx.Effects(
        position_periodic=(fx.PositionPeriodic(u.position_periodic.amplitude,
                                               u.position_periodic.period,
                                               u.position_periodic.phase)
                           if u.position_periodic else None),
        friction_map=(fx.FrictionMap(tuple(u.friction_map.positions),
                                     tuple(u.friction_map.factors)) if u.friction_map else None),
        friction_drift=(fx.FrictionDrift(tuple(u.friction_drift.times),
                                         tuple(u.friction_drift.factors))
                        if u.friction_drift else None),
        viscous_map=(fx.ViscousMap(tuple(u.viscous_map.positions),
                                   tuple(u.viscous_map.factors)) if u.viscous_map else None),
        viscous_drift=(fx.ViscousDrift(tuple(u.viscous_drift.times),
                                       tuple(u.viscous_drift.factors))
                       if u.viscous_drift else None),
        force_map=(fx.ForceMap(tuple(u.force_map.positions), tuple(u.force_map.forces))
                   if u.force_map else None),
        cogging=(fx.Cogging(u.cogging.amplitude, u.cogging.period, u.cogging.phase)
                 if u.cogging else None),
        preload_spring=(fx.PreloadSpring(u.preload_spring.stiffness,
                                         u.preload_spring.rest_position)
                        if u.preload_spring else None),
        backlash=fx.Backlash(u.backlash.gap) if u.backlash else None,
        stribeck_rise=(fx.StribeckRise(u.stribeck_rise.extra, u.stribeck_rise.velocity)
                       if u.stribeck_rise else None),
        thermal_drift=(fx.ThermalDrift(u.thermal_drift.rate, u.thermal_drift.time_constant)
                       if u.thermal_drift else None),
        dwell_stiction=(fx.DwellStiction(u.dwell_stiction.extra, u.dwell_stiction.time_constant,
                                         u.dwell_stiction.law, u.dwell_stiction.reversal)
                        if u.dwell_stiction else None),
    )


def plant_params(profile: StageProfile) -> PlantParams:
    f = profile.friction
    ps = profile.presliding
    return PlantParams(
        mass_kg=profile.mass,
        friction=MacroFriction(f.static, f.coulomb, f.viscous, f.stribeck_velocity,
                               f.stribeck_exponent),
        presliding=(PreslidingParams(ps.k1, ps.k2, ps.beta, ps.n, ps.lambda_, ps.alpha,
                                     ps.damping, ps.slide_friction, ps.slide_mass, ps.elements)
                    if ps else None),
        effects=effects_of(profile),
        macro_scatter=profile.scatter.macro,
        micro_scatter=profile.scatter.micro,
        travel_m=profile.limits.travel_max - profile.limits.travel_min,
    )


def drive_params(profile: StageProfile) -> DriveParams:
    d = profile.drive
    return DriveParams(d.resistance, d.inductance, d.torque_constant, d.emf_constant,
                       d.gear_ratio, d.lead, d.efficiency, d.max_voltage)


def limits_of(profile: StageProfile) -> Limits:
    lim = profile.limits
    return Limits(lim.travel_min, lim.travel_max, lim.max_force, profile.drive.max_voltage,
                  lim.min_width, lim.max_width)
