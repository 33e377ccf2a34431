"""Typed, closed experiment specs and stage profiles, read from YAML.

Every model forbids unknown keys; quantities accept unit strings ("10um", "200 ms") or plain
SI numbers and are SI floats once validated.  ``load_spec`` and ``load_profile`` turn any
problem into one SpecError naming file, line and field.
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Annotated, Any, Literal, Union

import yaml
from pydantic import (BaseModel, BeforeValidator, ConfigDict, Field, ValidationError,
                      model_validator)

from nanopos_cli.errors import SpecError, UnitError
from nanopos_cli.units import parse


def _q(dimension: str):
    def conv(v: Any) -> float:
        try:
            return parse(v, dimension)
        except UnitError as exc:
            raise ValueError(str(exc)) from exc
    return BeforeValidator(conv)


Length = Annotated[float, _q("length")]
Time = Annotated[float, _q("time")]
Force = Annotated[float, _q("force")]
Mass = Annotated[float, _q("mass")]
Stiffness = Annotated[float, _q("stiffness")]
Damping = Annotated[float, _q("damping")]
Rate = Annotated[float, _q("rate")]
PerLength = Annotated[float, _q("per_length")]
Voltage = Annotated[float, _q("voltage")]
Resistance = Annotated[float, _q("resistance")]
Inductance = Annotated[float, _q("inductance")]
TorqueConstant = Annotated[float, _q("torque_constant")]
EmfConstant = Annotated[float, _q("emf_constant")]
Frequency = Annotated[float, _q("frequency")]
Velocity = Annotated[float, _q("velocity")]
Drift = Annotated[float, _q("velocity_drift")]
Fraction = Annotated[float, _q("dimensionless")]


class Closed(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True, populate_by_name=True)


# ---- stage profile -------------------------------------------------------------------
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


class ThermalDriftSpec(Closed):
    rate: Drift
    time_constant: Time | None = Field(default=None, gt=0)


class UndeclaredSpec(Closed):
    position_periodic: PositionPeriodicSpec | None = None
    cogging: CoggingSpec | None = None
    preload_spring: PreloadSpringSpec | None = None
    backlash: BacklashSpec | None = None
    stribeck_rise: StribeckRiseSpec | None = None
    thermal_drift: ThermalDriftSpec | None = None


class PulseModelSpec(Closed):
    """What a sweep (or identify) learned about single pulses; seeds the positioning controller."""
    b: Annotated[float, _q("acceleration")] = Field(gt=0)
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


# ---- experiments -------------------------------------------------------------------
class OutputSpec(Closed):
    dir: str = "data/runs"
    formats: list[Literal["csv", "parquet"]] = ["csv", "parquet"]
    plot: bool = False


class Common(Closed):
    stage: Union[str, StageProfile] = "paper"
    backend: str = "sim"
    seed: int = 0
    output: OutputSpec = OutputSpec()


class PulseSpec(Common):
    kind: Literal["pulse"] = "pulse"
    width: Time = Field(default=0.2, gt=0)
    amplitude: Union[Force, str] = "1.25 Fs"
    settle_timeout: Time = Field(default=60.0, gt=0)


class AdaptiveSpec(Closed):
    amplitude: Union[Force, str] = "1.25 Fs"
    b0: Annotated[float, _q("acceleration")] | None = Field(default=None, gt=0)
    b_floor_fraction: float = Field(default=0.02, gt=0, lt=1)
    per_direction: bool = True
    forgetting: float = Field(default=0.8, gt=0, le=1)
    dead_zone: Length = Field(default=5e-9, ge=0)
    min_width: Time = Field(default=2e-3, gt=0)
    max_width: Time = Field(default=0.2, gt=0)


class PControlSpec(Closed):
    gain: Stiffness = Field(default=1.0e8, gt=0)
    max_force: Force = Field(default=600.0, gt=0)
    rate: Frequency = Field(default=200.0, gt=0)
    timeout: Time = Field(default=60.0, gt=0)


class PositionSpec(Common):
    kind: Literal["position"] = "position"
    target: Length = 10e-6
    start: Length = 0.0
    controller: Literal["adaptive", "p", "fixed-pulse"] = "adaptive"
    runs: int = Field(default=1, ge=1, le=100000)
    tolerance: Length = Field(default=10e-9, gt=0)
    p_threshold: Length = Field(default=3e-6, ge=0)
    max_pulses: int = Field(default=30, ge=1)
    max_time: Time = Field(default=300.0, gt=0)
    average_samples: int = Field(default=50, ge=1)
    settle_window: Time = Field(default=1.0, gt=0)
    settle_tol: Length = Field(default=4e-9, gt=0)
    p_control: PControlSpec = PControlSpec()
    adaptive: AdaptiveSpec = AdaptiveSpec()
    # the profile the controller plans with (default: the stage's own); on the simulator this
    # lets a declared model drive a stage whose profile has undeclared effects
    model: Union[str, StageProfile, None] = None


class WidthsSpec(Closed):
    """Either an explicit list, or a range: from, to, count, spacing."""
    values: list[Time] | None = None
    from_: Time = Field(default=1e-3, alias="from", gt=0)
    to: Time = Field(default=1.0, gt=0)
    count: int = Field(default=50, ge=2, le=10000)
    spacing: Literal["log", "linear"] = "log"

    def resolve(self) -> list[float]:
        import numpy as np
        if self.values:
            return sorted(float(v) for v in self.values)
        if self.spacing == "log":
            return [float(v) for v in np.geomspace(self.from_, self.to, self.count)]
        return [float(v) for v in np.linspace(self.from_, self.to, self.count)]


class SweepSpec(Common):
    kind: Literal["sweep"] = "sweep"
    widths: WidthsSpec = WidthsSpec()
    amplitude: Union[Force, str] = "1.25 Fs"
    repeats: int = Field(default=15, ge=1, le=10000)
    directions: Literal["both", "positive", "negative"] = "both"
    start_positions: int = Field(default=5, ge=1, le=100)
    start_span: Fraction = Field(default=0.8, gt=0, le=1)
    fit_max_width: Time = Field(default=0.2, gt=0)
    fit_min_displacement: Length | None = Field(default=None, ge=0)
    average_samples: int = Field(default=20, ge=1)
    settle_window: Time = Field(default=1.0, gt=0)
    settle_tol: Length = Field(default=4e-9, gt=0)
    settle_timeout: Time = Field(default=30.0, gt=0)
    confidence: float = Field(default=0.95, gt=0, lt=1)


class IdentifySpec(Common):
    kind: Literal["identify"] = "identify"
    positions: int = Field(default=10, ge=1, le=100)
    position_span: Fraction = Field(default=0.6, gt=0, le=1)
    speeds: int = Field(default=14, ge=3, le=200)
    speed_min: Velocity = Field(default=2e-6, gt=0)
    speed_max: Velocity = Field(default=150e-6, gt=0)
    step_time: Time = Field(default=2.5, gt=0)
    average_fraction: Fraction = Field(default=0.4, gt=0, le=1)
    steady_tol: Fraction = Field(default=0.05, gt=0)
    ramp_rate: Annotated[float, _q("force_rate")] = Field(default=20.0, gt=0)
    ramp_max_force: Force = Field(default=600.0, gt=0)
    motion_tol: Length = Field(default=30e-9, gt=0)
    stribeck: Literal["auto", "on", "off"] = "auto"


class PreslidingTestSpec(Common):
    kind: Literal["presliding"] = "presliding"
    load_source: Literal["weights", "motor"] = "weights"
    load_step: Force = Field(default=0.004, gt=0)
    max_load: Force = Field(default=5.0, gt=0)
    step_wait: Time = Field(default=3.0, gt=0)
    unload_levels: list[Fraction] = [0.3, 0.6, 0.9]
    creep_levels: list[Fraction] = [0.4, 0.6, 0.8]
    creep_time: Time = Field(default=10.0, gt=0)
    release_level: Fraction = Field(default=0.2, gt=0, lt=1)


class ExcitationSpec(Closed):
    """Back-and-forth moves over ``span`` from ``start`` at each plateau speed, trapezoidal
    velocity (the shape of the EMPS excitation), with a dwell after every move and an optional
    final hold."""
    start: Length = 0.0
    span: Length = Field(default=0.24, gt=0)
    speeds: list[Velocity] = Field(default=[0.042, 0.083, 0.125], min_length=1)
    acceleration: Annotated[float, _q("acceleration")] = Field(default=1.0, gt=0)
    dwell: Time = Field(default=0.3, ge=0)
    repeats: int = Field(default=1, ge=1, le=1000)
    hold: Time = Field(default=0.0, ge=0)      # a final rest: the reading's drift shows there

    @model_validator(mode="after")
    def _positive_speeds(self):
        if any(v <= 0 for v in self.speeds):
            raise ValueError("speeds must be positive")
        return self


class TrackSpec(Common):
    """Follow an excitation with the device's cascaded P-P loop, F = kv (kp (ref - x) - v),
    and log time_s, position_m, force_N: the record `diagnose` and `identify --data` read."""
    kind: Literal["track"] = "track"
    stage: Union[str, StageProfile] = "emps-like"
    excitation: ExcitationSpec = ExcitationSpec()
    rate: Frequency = Field(default=1000.0, gt=0)
    kp: Rate = Field(default=160.18, gt=0)
    kv: Damping = Field(default=243.45 * 35.15065, gt=0)
    max_force: Force | None = Field(default=None, gt=0)


SPEC_KINDS = {"pulse": PulseSpec, "position": PositionSpec, "sweep": SweepSpec,
              "identify": IdentifySpec, "presliding": PreslidingTestSpec, "track": TrackSpec}


# ---- loading ------------------------------------------------------------------------
@dataclass(frozen=True)
class Loaded:
    model: Any
    text: str
    path: str
    sha256: str


def _line_of(node, loc: tuple) -> int | None:
    """1-based line of the YAML node at pydantic location ``loc`` (best effort)."""
    line = node.start_mark.line + 1 if node is not None else None
    for key in loc:
        if isinstance(node, yaml.MappingNode):
            nxt = None
            for k, v in node.value:
                if k.value == key or (key == "lambda_" and k.value == "lambda"):
                    nxt, line = v, k.start_mark.line + 1
                    break
            if nxt is None:
                return line
            node = nxt
        elif isinstance(node, yaml.SequenceNode) and isinstance(key, int):
            if key < len(node.value):
                node = node.value[key]
                line = node.start_mark.line + 1
            else:
                return line
        else:
            return line
    return line


def _parse_yaml(text: str, path: str):
    try:
        node = yaml.compose(text, Loader=yaml.SafeLoader)
        data = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        line = mark.line + 1 if mark is not None else None
        problem = getattr(exc, "problem", None) or str(exc).splitlines()[0]
        raise SpecError(f"malformed YAML: {problem}", file=path, line=line) from exc
    if data is None:
        data = {}
    if not isinstance(data, dict):
        raise SpecError("expected a mapping at the top level", file=path, line=1)
    return node, data


def _validate(model_cls, data: dict, node, path: str, prefix: tuple = ()):
    try:
        return model_cls.model_validate(data)
    except ValidationError as exc:
        err = exc.errors()[0]
        loc = tuple(x for x in err["loc"] if not (isinstance(x, str) and x in (
            "str", "StageProfile", "float", "function-before[conv(), float]")))
        loc = tuple(x for x in loc if not str(x).startswith("function-"))
        field = ".".join(str(x) for x in prefix + loc) or None
        msg = err["msg"].removeprefix("Value error, ")
        if err["type"] == "extra_forbidden":
            msg = "unknown key"
        more = len(exc.errors()) - 1
        if more:
            msg += f" (and {more} more problem{'s' if more > 1 else ''})"
        raise SpecError(msg, file=path, line=_line_of(node, loc), field=field) from None


def _read(path: str | Path) -> str:
    p = Path(path)
    try:
        return p.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise SpecError("no such file", file=str(path)) from None
    except (OSError, UnicodeDecodeError) as exc:
        raise SpecError(f"cannot read: {exc}", file=str(path)) from exc


def packaged_experiments() -> Path:
    """The shipped example specs and stage profiles: the installed package's
    ``nanopos_cli._experiments`` (the checkout's experiments/, which the wheel ships)."""
    try:
        return Path(str(resources.files("nanopos_cli._experiments")))
    except ModuleNotFoundError:              # a bare checkout that was never installed
        return Path(__file__).resolve().parent.parent / "experiments"


def stage_names() -> list[str]:
    return sorted(p.stem for p in (packaged_experiments() / "stages").glob("*.yaml"))


def is_profile_name(ref: str) -> bool:
    """A bare name (no folder, no .yaml/.yml ending) names a shipped profile; else a path."""
    return "/" not in ref and "\\" not in ref and Path(ref).suffix not in (".yaml", ".yml")


def resolve_profile_path(ref: str, base_dir: str | Path | None = None) -> Path:
    """The file a stage reference means.  A bare name is always the shipped profile, whatever
    the working directory holds (a file of one's own is given by its path, ``./paper.yaml``);
    a relative path is relative to ``base_dir`` when given (the folder of the spec that names
    it), else to the working directory."""
    if is_profile_name(ref):
        cand = packaged_experiments() / "stages" / f"{ref}.yaml"
        if cand.is_file():
            return cand
        raise SpecError(f"no shipped stage profile named {ref!r} (shipped: "
                        f"{', '.join(stage_names())}); give a file of your own by its path, "
                        f"e.g. ./{ref}.yaml", field="stage")
    p = Path(ref).expanduser()
    if not p.is_absolute() and base_dir is not None:
        p = Path(base_dir) / p
    return p


def load_profile(name_or_path: str, base_dir: str | Path | None = None) -> Loaded:
    path = resolve_profile_path(name_or_path, base_dir)
    text = _read(path)
    node, data = _parse_yaml(text, str(path))
    model = _validate(StageProfile, data, node, str(path))
    _check_profile(model, str(path), node)
    return Loaded(model, text, str(path), hashlib.sha256(text.encode()).hexdigest())


def _check_profile(m: StageProfile, path: str, node) -> None:
    if m.friction.coulomb > m.friction.static:
        raise SpecError("coulomb friction exceeds static friction", file=path,
                        line=_line_of(node, ("friction", "coulomb")), field="friction.coulomb")
    if m.limits.travel_min >= m.limits.travel_max:
        raise SpecError("travel_min must be below travel_max", file=path,
                        line=_line_of(node, ("limits", "travel_min")), field="limits.travel_min")


def load_spec(path: str | Path | None, kind: str) -> Loaded:
    """Read and validate an experiment spec of ``kind``; None means the shipped example."""
    if path is None:
        path = packaged_experiments() / f"{kind}.yaml"
    text = _read(path)
    node, data = _parse_yaml(text, str(path))
    got = data.get("kind", kind)
    if got != kind:
        raise SpecError(f"this is a {got!r} spec, not {kind!r}", file=str(path),
                        line=_line_of(node, ("kind",)), field="kind")
    model = _validate(SPEC_KINDS[kind], data, node, str(path))
    if isinstance(model.stage, StageProfile):
        _check_profile(model.stage, str(path), None)
    # a profile path in a spec is relative to the spec's folder, not to where one runs it
    for key in ("stage", "model"):
        ref = getattr(model, key, None)
        if (isinstance(ref, str) and not is_profile_name(ref)
                and not Path(ref).expanduser().is_absolute()):
            model = model.model_copy(update={key: str(Path(path).parent / ref)})
    return Loaded(model, text, str(path), hashlib.sha256(text.encode()).hexdigest())


def validate_file(path: str | Path) -> Loaded:
    """Validate a spec of whatever kind it declares, or a stage profile (no ``kind``)."""
    text = _read(path)
    node, data = _parse_yaml(text, str(path))
    kind = data.get("kind")
    if kind is None:
        if "mass" in data and "friction" in data:
            return load_profile(str(path))
        raise SpecError("no 'kind' key: say which experiment this spec is for "
                        f"({', '.join(SPEC_KINDS)})", file=str(path), line=1, field="kind")
    if kind not in SPEC_KINDS:
        raise SpecError(f"unknown kind {kind!r} (known: {', '.join(SPEC_KINDS)})",
                        file=str(path), line=_line_of(node, ("kind",)), field="kind")
    return load_spec(path, kind)


def stage_of(spec, override: str | None = None) -> tuple[StageProfile, dict]:
    """The stage profile a spec uses (or ``override``), with its provenance."""
    ref = override if override is not None else spec.stage
    if isinstance(ref, StageProfile):
        return ref, {"stage": "inline"}
    loaded = load_profile(ref)
    return loaded.model, {"stage": ref, "stage_file": loaded.path, "stage_sha256": loaded.sha256,
                          "stage_source": "shipped" if is_profile_name(ref) else "file"}


def force_value(value: float | str, profile: StageProfile, field: str = "amplitude",
                static_N: float | None = None) -> float:
    """A force given as SI/unit string or as a multiple of static friction ("1.25 Fs"; the
    profile's, or ``static_N`` where the model knows the local value)."""
    if isinstance(value, (int, float)):
        return float(value)
    s = value.strip()
    if s.endswith("Fs"):
        try:
            k = float(s[:-2].strip() or "1")
        except ValueError:
            raise SpecError(f"cannot read {value!r} as a multiple of Fs", field=field) from None
        return k * (profile.friction.static if static_N is None else static_N)
    try:
        return parse(s, "force")
    except UnitError as exc:
        raise SpecError(str(exc), field=field) from exc
