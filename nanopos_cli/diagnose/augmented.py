"""The declared profile plus the effects a diagnosis found: the augmented model."""

from __future__ import annotations


def augmented_profile(profile, fragment: dict) -> dict:
    """The declared profile plus the effects diagnose found, as a complete stage profile
    (YAML-ready): what ``position --model`` and ``sweep --stage`` take.  Mass and friction stay
    the declared ones (the diagnosis's refit of them is in the report), so the two models
    differ by the effects alone; ``undeclared`` is dropped: the model does not know it."""
    d = profile.model_dump(mode="json", by_alias=True, exclude_none=True)
    d.pop("undeclared", None)
    d["name"] = f"{profile.name}-augmented"
    d["description"] = f"{profile.name} with the effects nanopos diagnose found."
    eff = dict(d.get("effects") or {})
    eff.update(fragment.get("effects", {}))
    from nanopos_cli.units import parse
    for key, level, unit, declared in (
            ("friction_map", "coulomb", "force", profile.friction.coulomb),
            ("friction_drift", "coulomb", "force", profile.friction.coulomb),
            ("viscous_map", "viscous", "damping", profile.friction.viscous),
            ("viscous_drift", "viscous", "damping", profile.friction.viscous)):
        fm = eff.get(key)
        if fm and fragment.get("friction", {}).get(level) and declared > 0:
            # the factors are relative to the diagnosis's own friction level; the profile
            # keeps its declared one, so the factors carry the ratio and the levels stay
            # measured
            ratio = parse(fragment["friction"][level], unit) / declared
            eff[key] = {**fm, "factors": [round(v * ratio, 5) for v in fm["factors"]]}
    d["effects"] = eff
    from nanopos_cli.config.profile import StageProfile
    StageProfile.model_validate(d)          # it must load back
    return d
