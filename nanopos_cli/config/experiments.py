"""Experiment specs, one closed model per command (pulse, position, sweep, identify, presliding,
track, breakaway); SPEC_KINDS maps a spec's ``kind`` to its model."""

from __future__ import annotations

from typing import Annotated, Literal, Union

from pydantic import Field, field_validator, model_validator

from nanopos_cli.config.profile import StageProfile
from nanopos_cli.config.quantities import (
    Closed,
    Force,
    Fraction,
    Frequency,
    Length,
    Time,
    quantity,
    relative,
)

# a quantity, or a form relative to the profile ("1 tau", "0.4 resolution", "auto"):
# config/relative.py resolves it when the plan is made
RelLength = Annotated[Union[float, str], relative("length")]
RelTime = Annotated[Union[float, str], relative("time")]
RelForce = Annotated[Union[float, str], relative("force")]
RelStiffness = Annotated[Union[float, str], relative("stiffness")]
RelVelocity = Annotated[Union[float, str], relative("velocity")]
RelAcceleration = Annotated[Union[float, str], relative("acceleration")]
RelRate = Annotated[Union[float, str], relative("rate")]
RelDamping = Annotated[Union[float, str], relative("damping")]
RelFrequency = Annotated[Union[float, str], relative("frequency")]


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
    width: RelTime = "auto"         # auto: the longest adaptive pulse (200 ms, paper stage)
    amplitude: RelForce = "1.25 Fs"
    settle_window: RelTime = "1 tau"
    settle_tol: RelLength = "0.2 resolution"
    settle_timeout: Time = Field(default=60.0, gt=0)


class AdaptiveSpec(Closed):
    amplitude: RelForce = "1.25 Fs"
    b0: Annotated[float, quantity("acceleration")] | None = Field(default=None, gt=0)
    b_floor_fraction: float = Field(default=0.02, gt=0, lt=1)
    per_direction: bool = True
    # a b of its own for a pulse against the last one; auto: with the predict rest rule
    after_reversal: bool | Literal["auto"] = "auto"
    forgetting: float = Field(default=0.8, gt=0, le=1)
    dead_zone: RelLength = "0.5 resolution"   # moves smaller than this do not adapt b
    min_width: RelTime = "auto"     # auto: eq. (2)'s width for 0.12 sensor step (2 ms, paper)
    max_width: RelTime = "auto"     # auto: 0.2675 M / c (200 ms on the paper stage)


class PControlSpec(Closed):
    gain: RelStiffness = "auto"     # auto: F_s over 0.9 of the P threshold (config/derived.py)
    # a force, or relative ("0.6 limit", "2 Fs"); auto: the force limit with a braking curve,
    # 0.6 of it without (the paper's law)
    max_force: RelForce = "auto"
    rate: RelFrequency = "auto"   # auto: 200 Hz, faster where the gain needs it
    # velocity damping of the approach, N s/m; auto: critical damping of the loop,
    # 2 sqrt(gain M) - c (config/derived.py); 0 (default): the paper's pure P law
    damping: RelDamping = 0.0
    # the approach's braking curve (control/pcontrol.py): its deceleration, auto: 0.8 of the
    # force limit's and Coulomb friction's, (F_max + F_c) / M; 0: none, the paper's P law
    brake: RelAcceleration = "auto"
    brake_gain: RelDamping = "auto"   # auto: M / 20 ms
    brake_standoff: RelLength = "auto"   # where it stops before the target; auto: 0.3 p_threshold
    timeout: Time = Field(default=60.0, gt=0)


class ApproachSpec(PControlSpec):
    """The identification's P move to each position: the paper's law at 0.6 of the force
    limit (it does not use a braking curve)."""
    max_force: RelForce = "0.6 limit"
    brake: RelAcceleration = 0.0


class PositionSpec(Common):
    kind: Literal["position"] = "position"
    target: Length = 10e-6
    start: Length = 0.0
    controller: Literal["adaptive", "p", "fixed-pulse"] = "adaptive"
    runs: int = Field(default=1, ge=1, le=100000)
    tolerance: Union[Length, str] = "1 resolution"   # a length, or "k resolution", "k noise"
    p_threshold: RelLength = "auto"   # auto: eq. (2)'s reach at half the longest pulse
    max_pulses: int = Field(default=30, ge=1)
    max_time: Time = Field(default=300.0, gt=0)
    # simulator only: after the stop, hold this long with no drive and check the true position
    # again (creep and spring-back go on after a short last pulse); 0 s: no hold
    hold: Time = Field(default=60.0, ge=0)
    # before a stop is final: rest this many settle windows again and read again (0: none)
    confirm_windows: int = Field(default=0, ge=0, le=20)
    # when is the stage at rest, and where: "predict" fits the model's spring-back to the
    # readings and decides as soon as they allow (control/rest.py); "window" waits for a
    # settle window of stable readings after every pulse (the paper's way, before issue 15);
    # "auto": predict where the model's spring-back does not depend on the contact's history
    rest: Literal["auto", "predict", "window"] = "auto"
    average_samples: int = Field(default=50, ge=1)
    settle_window: RelTime = "1 tau"
    settle_tol: RelLength = "0.4 resolution"
    p_settle_window: RelTime = "0.5 tau"      # rest at the end of the P phase
    p_settle_tol: RelLength = "1 resolution"
    p_control: PControlSpec = PControlSpec()
    adaptive: AdaptiveSpec = AdaptiveSpec()
    # the profile the controller plans with (default: the stage's own); on the simulator this
    # lets a declared model drive a stage whose profile has undeclared effects
    model: Union[str, StageProfile, None] = None


class WidthsSpec(Closed):
    """Either an explicit list, or a range: from, to, count, spacing."""
    values: list[RelTime] | None = None
    # auto: 0.001338 and 1.338 M / c (1 ms and 1 s on the paper stage), within the limits
    from_: RelTime = Field(default="auto", alias="from")
    to: RelTime = "auto"
    count: int = Field(default=50, ge=2, le=10000)
    spacing: Literal["log", "linear"] = "log"

    @model_validator(mode="after")
    def _some_widths(self):
        if self.values is not None and not self.values:
            raise ValueError("an empty list of widths: the sweep would have no pulse")
        return self

    def resolve(self, profile) -> list[float]:
        import numpy as np

        from nanopos_cli.config.relative import resolved
        if self.values:
            return sorted(resolved(v, "time", profile, f"widths.values.{i}")
                          for i, v in enumerate(self.values))
        from nanopos_cli.config.derived import mechanical_time_s
        lim, taum = profile.limits, mechanical_time_s(profile)
        lo = resolved(self.from_, "time", profile, "widths.from",
                      auto=lambda: max(lim.min_width, 0.001338 * taum))
        hi = resolved(self.to, "time", profile, "widths.to",
                      auto=lambda: min(lim.max_width, 1.338 * taum))
        if lo >= hi:
            from nanopos_cli.errors import SpecError
            raise SpecError(f"the range from {lo * 1e3:g} ms to {hi * 1e3:g} ms holds no widths "
                            f"(from must be below to)", field="widths")
        if self.spacing == "log":
            return [float(v) for v in np.geomspace(lo, hi, self.count)]
        return [float(v) for v in np.linspace(lo, hi, self.count)]


class SweepSpec(Common):
    kind: Literal["sweep"] = "sweep"
    widths: WidthsSpec = WidthsSpec()
    amplitude: RelForce = "1.25 Fs"
    repeats: int = Field(default=15, ge=1, le=10000)
    directions: Literal["both", "positive", "negative"] = "both"
    start_positions: int = Field(default=5, ge=1, le=100)
    start_span: Fraction = Field(default=0.8, gt=0, le=1)
    fit_max_width: Time = Field(default=0.2, gt=0)
    fit_min_displacement: Length | None = Field(default=None, ge=0)
    average_samples: int = Field(default=20, ge=1)
    settle_window: RelTime = "1 tau"
    settle_tol: RelLength = "0.4 resolution"
    settle_timeout: Time = Field(default=30.0, gt=0)
    confidence: float = Field(default=0.95, gt=0, lt=1)


class IdentifySpec(Common):
    kind: Literal["identify"] = "identify"
    positions: int = Field(default=10, ge=1, le=100)
    position_span: Fraction = Field(default=0.6, gt=0, le=1)
    speeds: int = Field(default=14, ge=3, le=200)
    # auto (config/derived.py): speed_max 0.95 F_c / c within a fifth of the travel per
    # direction, speed_min speed_max / 75, step_time 6.4 voltage-mode time constants, at
    # least 200 sensor samples (150 um/s, 2 um/s and 2.5 s on the paper stage)
    speed_min: RelVelocity = "auto"
    speed_max: RelVelocity = "auto"
    step_time: RelTime = "auto"
    average_fraction: Fraction = Field(default=0.4, gt=0, le=1)
    steady_tol: Fraction = Field(default=0.05, gt=0)
    ramp_rate: Annotated[float, quantity("force_rate")] = Field(default=20.0, gt=0)
    ramp_max_force: RelForce = "0.6 limit"
    motion_tol: RelLength = "3 resolution"
    stribeck: Literal["auto", "on", "off"] = "auto"
    approach: ApproachSpec = ApproachSpec()
    approach_settle_window: RelTime = "0.5 tau"
    approach_settle_tol: RelLength = "2 resolution"
    # rest before each breakaway ramp
    settle_window: RelTime = "1 tau"
    settle_tol: RelLength = "0.4 resolution"
    settle_timeout: Time = Field(default=30.0, gt=0)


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
    start: RelLength = "auto"                 # auto: the span centred in the travel
    span: RelLength = "auto"                  # 0.775 travel, a pass at most 6 s (track.py)
    # the EMPS record's plateaus (42, 83, 125 mm/s on emps-like) as fractions of vtop
    speeds: list[RelVelocity] = Field(default=["0.03775 vtop", "0.0746 vtop", "0.1124 vtop"],
                                      min_length=1)
    acceleration: RelAcceleration = "0.25 amax"   # 1 m/s^2 on emps-like
    dwell: Time = Field(default=0.3, ge=0)
    repeats: int = Field(default=1, ge=1, le=1000)
    hold: Time = Field(default=0.0, ge=0)      # a final rest: the reading's drift shows there

    @model_validator(mode="after")
    def _positive_speeds(self):
        if any(isinstance(v, float) and v <= 0 for v in self.speeds):
            raise ValueError("speeds must be positive")
        return self


class TrackSpec(Common):
    """Follow an excitation with the device's cascaded P-P loop, F = kv (kp (ref - x) - v),
    and log time_s, position_m, force_N: the record `diagnose` and `identify --data` read."""
    kind: Literal["track"] = "track"
    stage: Union[str, StageProfile] = "emps-like"
    excitation: ExcitationSpec = ExcitationSpec()
    rate: Frequency = Field(default=1000.0, gt=0)
    kp: RelRate = "auto"          # auto: 0.16 rate (160.18 /s at 1 kHz, the EMPS device's)
    kv: RelDamping = "auto"       # auto: 0.09 M rate (8557 N s/m on emps-like, the EMPS device's)
    max_force: Force | None = Field(default=None, gt=0)


class BreakawaySpec(Common):
    """Slide-hold-slide breakaway tests (docs/diagnosis.md 1.1): slide with a pulse, stop, rest for a
    dwell with no drive, then ramp the force until the stage moves; every dwell, after a slide
    the same way and the opposite way, in both directions, in a random order (seeded)."""
    kind: Literal["breakaway"] = "breakaway"
    dwells: list[Time] = Field(default=[0.5, 1.0, 2.0, 5.0, 10.0, 20.0, 50.0], min_length=2)
    previous: list[Literal["same", "opposite"]] = Field(default=["same", "opposite"],
                                                        min_length=1)
    directions: Literal["both", "positive", "negative"] = "both"
    repeats: int = Field(default=2, ge=1, le=1000)
    slide_amplitude: RelForce = "1.25 Fs"
    slide_width: RelTime = "50 ms"
    coast: Time = Field(default=0.3, gt=0)     # after the slide: the stop is found in it
    ramp_rate: Annotated[float, quantity("force_rate")] = Field(default=500.0, gt=0)
    ramp_max_force: RelForce = "0.6 limit"
    motion_tol: RelLength = "3 resolution"     # sliding: this far within 10 ms
    ramp_stop: RelLength = "0.5 um"           # the ramp ends once the stage has slid this far
    order: Literal["random", "sequential"] = "random"

    @field_validator("dwells")
    @classmethod
    def _positive(cls, v):
        if any(d <= 0 for d in v):
            raise ValueError("dwells must be positive")
        return v

    @field_validator("coast")
    @classmethod
    def _coast(cls, v, info):
        dwells = info.data.get("dwells")
        if dwells and min(dwells) < v:
            raise ValueError(f"coast ({v:g} s), in which the slide's stop is found, is longer "
                             f"than the shortest dwell ({min(dwells):g} s)")
        return v


SPEC_KINDS = {"pulse": PulseSpec, "position": PositionSpec, "sweep": SweepSpec,
              "identify": IdentifySpec, "presliding": PreslidingTestSpec, "track": TrackSpec,
              "breakaway": BreakawaySpec}
