"""Writing a stage profile as YAML: SI values with their units, and a comment on each value
saying where it comes from (measured, with its 95 % interval, given, or a default)."""

from __future__ import annotations

import json
from pathlib import Path

from nanopos_cli.config.profile import StageProfile
from nanopos_cli.config.quantities import Closed

UNITS = {
    "mass": "kg",
    "friction.static": "N", "friction.coulomb": "N", "friction.viscous": "N s/m",
    "friction.stribeck_velocity": "m/s",
    "presliding.k1": "N/m", "presliding.k2": "N/m", "presliding.beta": "/m",
    "presliding.lambda": "m", "presliding.alpha": "/s", "presliding.damping": "N s/m",
    "presliding.slide_friction": "N", "presliding.slide_mass": "kg",
    "drive.resistance": "Ohm", "drive.inductance": "H", "drive.torque_constant": "N m/A",
    "drive.emf_constant": "V s/rad", "drive.lead": "m", "drive.max_voltage": "V",
    "sensor.resolution": "m", "sensor.noise_rms": "m", "sensor.sample_rate": "Hz",
    "limits.travel_min": "m", "limits.travel_max": "m", "limits.max_force": "N",
    "limits.min_width": "s", "limits.max_width": "s",
    "pulse_model.b": "m/s^2", "pulse_model.amplitude": "N", "pulse_model.fit_max_width": "s",
}


def profile_yaml(profile: StageProfile, provenance: dict[str, str], header: str = "") -> str:
    """The profile as YAML text (loadable by load_profile); ``provenance``: dotted field name ->
    a comment (fields without one get none)."""
    lines = [f"# {ln}" if ln else "#" for ln in header.splitlines()]
    _emit(profile, "", 0, provenance, lines)
    return "\n".join(lines) + "\n"


def _emit(model: Closed, prefix: str, indent: int, provenance: dict, lines: list[str]) -> None:
    pad = "  " * indent
    for name, info in type(model).model_fields.items():
        key = info.alias or name
        value = getattr(model, name)
        dotted = f"{prefix}{key}"
        if value is None:
            continue
        if isinstance(value, Closed):
            if not value.model_dump(exclude_none=True) and key in ("undeclared", "effects"):
                continue
            lines.append(f"{pad}{key}:")
            _emit(value, dotted + ".", indent + 1, provenance, lines)
            continue
        text = _value(value, UNITS.get(dotted))
        note = provenance.get(dotted)
        lines.append(f"{pad}{key}: {text}" + (f"    # {note}" if note else ""))


def _value(value, unit: str | None) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, (int, float)):
        return f"{value:.8g} {unit}" if unit else (f"{value:.8g}" if isinstance(value, float)
                                                   else str(value))
    return json.dumps(str(value))          # a YAML-safe quoted string


def write_profile(path: Path, profile: StageProfile, provenance: dict[str, str],
                  header: str = "") -> Path:
    from nanopos_cli.io.records import write_atomic
    write_atomic(Path(path), profile_yaml(profile, provenance, header))
    return Path(path)
