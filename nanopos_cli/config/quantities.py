"""Quantities with units in YAML: pydantic types that parse "10um", "200 ms" once, to SI floats,
and the closed base model every spec and profile derives from (unknown keys are errors)."""

from __future__ import annotations

from typing import Annotated, Any

from pydantic import BaseModel, BeforeValidator, ConfigDict

from nanopos_cli.errors import UnitError
from nanopos_cli.units import parse


def quantity(dimension: str):
    def conv(v: Any) -> float:
        try:
            return parse(v, dimension)
        except UnitError as exc:
            raise ValueError(str(exc)) from exc
    return BeforeValidator(conv)


# profile references a spec quantity may be relative to (config/relative.py resolves them)
REFERENCE_NAMES = {"force": ("Fs", "Fc", "limit"), "length": ("resolution", "noise", "travel"),
                   "time": ("tau", "taum"), "velocity": ("vmax", "vtop"),
                   "acceleration": ("amax",)}


def split_reference(text: str, refs) -> tuple[str, float] | None:
    """("k REF" with REF one of ``refs``) -> (REF, k), a bare "REF" meaning k = 1; None when
    the text names no reference; ValueError when k is not a number."""
    for ref in refs:
        if text.endswith(ref) and (len(text) == len(ref) or not text[-len(ref) - 1].isalpha()):
            k = text[: -len(ref)].strip() or "1"
            try:
                return ref, float(k)
            except ValueError:
                raise ValueError(f"cannot read {text!r} as a multiple of {ref}") from None
    return None


def relative(dimension: str):
    """A quantity of ``dimension`` in SI, or kept as text when relative to the profile ("1.25
    Fs", "2 resolution") or "auto": checked here (a bad unit is an error of the spec's line),
    resolved when the plan is made."""
    refs = REFERENCE_NAMES.get(dimension, ())

    def conv(v: Any):
        if isinstance(v, str):
            text = v.strip()
            if text == "auto" or split_reference(text, refs) is not None:
                return text
        try:
            return parse(v, dimension)
        except UnitError as exc:
            hint = f" (or k {'/'.join(refs)}, or auto)" if refs else " (or auto)"
            raise ValueError(f"{exc}{hint}") from exc
    return BeforeValidator(conv)


Length = Annotated[float, quantity("length")]
Time = Annotated[float, quantity("time")]
Force = Annotated[float, quantity("force")]
Mass = Annotated[float, quantity("mass")]
Stiffness = Annotated[float, quantity("stiffness")]
Damping = Annotated[float, quantity("damping")]
Rate = Annotated[float, quantity("rate")]
PerLength = Annotated[float, quantity("per_length")]
Voltage = Annotated[float, quantity("voltage")]
Resistance = Annotated[float, quantity("resistance")]
Inductance = Annotated[float, quantity("inductance")]
TorqueConstant = Annotated[float, quantity("torque_constant")]
EmfConstant = Annotated[float, quantity("emf_constant")]
Frequency = Annotated[float, quantity("frequency")]
Velocity = Annotated[float, quantity("velocity")]
Drift = Annotated[float, quantity("velocity_drift")]
Fraction = Annotated[float, quantity("dimensionless")]


class Closed(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True, populate_by_name=True,
                              defer_build=True)
