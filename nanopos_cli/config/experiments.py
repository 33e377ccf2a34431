"""Experiment specs, one closed model per command (pulse, position, sweep, identify, presliding,
track); SPEC_KINDS maps a spec's ``kind`` to its model."""

from __future__ import annotations

from typing import Annotated, Literal, Union

from pydantic import Field, model_validator

from nanopos_cli.config.profile import StageProfile
from nanopos_cli.config.quantities import (
    Closed,
    Damping,
    Force,
    Fraction,
    Frequency,
    Length,
    Rate,
    Stiffness,
    Time,
    Velocity,
    quantity,
)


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
    b0: Annotated[float, quantity("acceleration")] | None = Field(default=None, gt=0)
    b_floor_fraction: float = Field(default=0.02, gt=0, lt=1)
    per_direction: bool = True
    forgetting: float = Field(default=0.8, gt=0, le=1)
    dead_zone: Length = Field(default=5e-9, ge=0)
    min_width: Time = Field(default=2e-3, gt=0)
    max_width: Time = Field(default=0.2, gt=0)


class PControlSpec(Closed):
    gain: Stiffness = Field(default=1.0e8, gt=0)
    max_force: Union[Force, str] = "0.6 limit"     # a force, or relative: "0.6 limit", "2 Fs"
    rate: Frequency = Field(default=200.0, gt=0)
    timeout: Time = Field(default=60.0, gt=0)


class PositionSpec(Common):
    kind: Literal["position"] = "position"
    target: Length = 10e-6
    start: Length = 0.0
    controller: Literal["adaptive", "p", "fixed-pulse"] = "adaptive"
    runs: int = Field(default=1, ge=1, le=100000)
    tolerance: Union[Length, str] = "1 resolution"   # a length, or "k resolution", "k noise"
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

    @model_validator(mode="after")
    def _some_widths(self):
        if self.values is not None and not self.values:
            raise ValueError("an empty list of widths: the sweep would have no pulse")
        if self.values is None and self.from_ >= self.to:
            raise ValueError(f"the range from {self.from_ * 1e3:g} ms to {self.to * 1e3:g} ms "
                             f"holds no widths (from must be below to)")
        return self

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
    ramp_rate: Annotated[float, quantity("force_rate")] = Field(default=20.0, gt=0)
    ramp_max_force: Union[Force, str] = "0.6 limit"
    motion_tol: Length = Field(default=30e-9, gt=0)
    stribeck: Literal["auto", "on", "off"] = "auto"
    # the P move to each identification position (checked against the profile's limits)
    approach: PControlSpec = PControlSpec()
    approach_settle_window: Time = Field(default=0.5, gt=0)
    approach_settle_tol: Length = Field(default=20e-9, gt=0)
    # rest before each breakaway ramp
    settle_window: Time = Field(default=1.0, gt=0)
    settle_tol: Length = Field(default=4e-9, gt=0)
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
    start: Length = 0.0
    span: Length = Field(default=0.24, gt=0)
    speeds: list[Velocity] = Field(default=[0.042, 0.083, 0.125], min_length=1)
    acceleration: Annotated[float, quantity("acceleration")] = Field(default=1.0, gt=0)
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
