"""Quantities given relative to the stage profile, resolved when a plan is made.

A spec may give a force as "600 N" or relative to the profile: "1.25 Fs" (static friction),
"0.8 Fc" (Coulomb friction), "0.6 limit" (the force limit); a length as "10 nm" or "2
resolution" (the sensor's step; its noise when it has no quantiser; 10 nm for an ideal
sensor), "3 noise" (its rms noise).  The shipped specs use the relative
forms, so every command runs on every valid profile without edits; the resolved SI value is in
the run's plan."""

from __future__ import annotations

import math

from nanopos_cli.config.profile import StageProfile
from nanopos_cli.errors import SpecError, UnitError
from nanopos_cli.units import parse

IDEAL_SENSOR_STEP_M = 10e-9   # "k resolution" on an ideal sensor (no step, no noise): the
                              # paper's interferometer step


def _sensor_step(p: StageProfile) -> float:
    """The sensor's step; its noise when it has no quantiser; else IDEAL_SENSOR_STEP_M."""
    return p.sensor.resolution or p.sensor.noise_rms or IDEAL_SENSOR_STEP_M


REFERENCES = {
    "force": {"Fs": lambda p: p.friction.static, "Fc": lambda p: p.friction.coulomb,
              "limit": lambda p: p.limits.max_force},
    "length": {"resolution": _sensor_step, "noise": lambda p: p.sensor.noise_rms},
}


def resolved(value, dimension: str, profile: StageProfile, field: str) -> float:
    """``value`` in SI, positive and finite: a number, a quantity ("600 N"), or "k REF" with
    REF one of the profile references of ``dimension``."""
    out = _resolve(value, dimension, profile, field)
    if not (out > 0 and math.isfinite(out)):
        raise SpecError(f"{value!r} resolves to {out:g}: must be positive", field=field)
    return out


def _resolve(value, dimension: str, profile: StageProfile, field: str) -> float:
    if isinstance(value, (int, float)) and not isinstance(value, bool):
        return float(value)
    text = str(value).strip()
    refs = REFERENCES.get(dimension, {})
    for ref, of in refs.items():
        if text.endswith(ref):
            k = text[: -len(ref)].strip() or "1"
            try:
                return float(k) * of(profile)
            except ValueError:
                raise SpecError(f"cannot read {value!r} as a multiple of {ref}",
                                field=field) from None
    try:
        return parse(text, dimension)
    except UnitError as exc:
        hint = f" or k {'/'.join(refs)}" if refs else ""
        raise SpecError(f"{exc}{hint}", field=field) from None
