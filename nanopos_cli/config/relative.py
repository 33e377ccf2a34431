"""Quantities given relative to the stage profile, resolved when a plan is made.

A spec may give a quantity absolutely ("600 N") or relative to the profile:

* force: "1.25 Fs" (static friction), "0.8 Fc" (Coulomb friction), "0.6 limit" (force limit);
* length: "2 resolution" (the sensor's step; its noise when it has no quantiser; 10 nm for an
  ideal sensor), "3 noise" (its rms noise), "0.8 travel" (the length of the travel);
* time: "1 tau" (the stage's settling time constant, derived.settling_time_s), "0.2 taum"
  (the mechanical time constant M / c);
* velocity: "0.05 vmax" (the speed the force limit holds against friction, derived.max_speed),
  "0.1 vtop" (the fastest the stage gets on its travel, derived.top_speed);
* acceleration: "0.25 amax" (the force limit's acceleration beyond Coulomb friction);
* "auto" where a field has a derived default (the P gain, the P threshold, loop gains).

The shipped specs use these forms, so every command runs on every valid profile without edits;
the resolved SI values are in the run's plan (``spec.resolved.json``)."""

from __future__ import annotations

import math
from typing import Callable

from nanopos_cli.config import derived
from nanopos_cli.config.profile import StageProfile
from nanopos_cli.config.quantities import REFERENCE_NAMES, split_reference
from nanopos_cli.errors import SpecError, UnitError
from nanopos_cli.units import parse

IDEAL_SENSOR_STEP_M = derived.IDEAL_SENSOR_STEP_M

REFERENCES: dict[str, dict[str, Callable[[StageProfile], float]]] = {
    "force": {"Fs": lambda p: p.friction.static, "Fc": lambda p: p.friction.coulomb,
              "limit": lambda p: p.limits.max_force},
    "length": {"resolution": derived.sensor_step_m, "noise": lambda p: p.sensor.noise_rms,
               "travel": lambda p: p.limits.travel_max - p.limits.travel_min},
    "time": {"tau": derived.settling_time_s, "taum": derived.mechanical_time_s},
    "velocity": {"vmax": derived.max_speed, "vtop": derived.top_speed},
    "acceleration": {"amax": derived.max_acceleration},
}


assert {d: tuple(r) for d, r in REFERENCES.items()} == REFERENCE_NAMES


def resolved(value, dimension: str, profile: StageProfile, field: str,
             auto: Callable[[], float] | None = None, local: dict | None = None,
             positive: bool = True) -> float:
    """``value`` in SI, finite (and positive unless ``positive`` is False): a number, a
    quantity ("600 N"), "k REF" with REF one of the profile references of ``dimension``
    (``local`` overrides a reference's value, e.g. the friction at the target), or "auto"
    when the field has a derived default (``auto``)."""
    out = _resolve(value, dimension, profile, field, auto, local or {})
    if not math.isfinite(out) or (positive and not out > 0):
        raise SpecError(f"{value!r} resolves to {out:g}: must be "
                        f"{'positive and ' if positive else ''}finite", field=field)
    return out


def _resolve(value, dimension, profile, field, auto, local) -> float:
    if isinstance(value, (int, float)) and not isinstance(value, bool):
        return float(value)
    text = str(value).strip()
    if text == "auto":
        if auto is None:
            raise SpecError("has no derived default: give a value", field=field)
        return float(auto())
    refs = REFERENCES.get(dimension, {})
    try:
        found = split_reference(text, refs)
    except ValueError as exc:
        raise SpecError(str(exc), field=field) from None
    if found is not None:
        ref, factor = found
        return factor * (local[ref] if ref in local else refs[ref](profile))
    try:
        return parse(text, dimension)
    except UnitError as exc:
        hint = f" or k {'/'.join(refs)}" if refs else ""
        hint += " or auto" if auto is not None else ""
        raise SpecError(f"{exc}{hint}", field=field) from None
