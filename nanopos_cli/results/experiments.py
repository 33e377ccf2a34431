"""The results of the experiment commands: pulse, position, sweep, identify, presliding,
track, breakaway."""

from __future__ import annotations

from typing import Optional

from pydantic import Field

from nanopos_cli.results.base import Fragment, Interval, Open, Recorded, Result


class PulseResult(Recorded):
    """One force pulse from rest, beside the closed forms of eqs. (2) and (3)."""
    width_s: float
    amplitude_N: float
    displacement_m: float = Field(description="Measured displacement (sensor).")
    eq2_m: float = Field(description="Eq. (2): X = b t^2.")
    eq3_m: float = Field(description="Eq. (3): the exact macro displacement.")
    diff_from_eq3: float = Field(description="displacement_m / eq3_m - 1.")
    rested: bool
    settle_time_s: float
    stage: str
    displacement_true_m: Optional[float] = Field(
        None, description="The simulated stage's true displacement (absent on a real one).")


class PPhase(Result):
    used: bool
    rested: Optional[bool] = None
    time_s: Optional[float] = None
    error_after_m: Optional[float] = None


class RestWatch(Result):
    observed_s: float
    decided: int
    fallbacks: int


class PositionResult(Recorded):
    """One closed-loop move: P control, then adaptive pulses."""
    controller: str
    target_m: float
    start_m: float
    final_error_m: float = Field(description="Target minus the final reading.")
    pulses: int = Field(description="Pulses after the P phase.")
    settle_time_s: float
    stop_reason: str = Field(description="within_tolerance, max_pulses, max_time, p_rest or "
                                         "p_timeout.")
    tolerance_m: float
    reading_uncertainty_m: float
    p_phase: PPhase
    amplitude_escalations: int
    rest_rule: str = Field(description="predict or window, as rest: auto chose.")
    rest_watch: Optional[RestWatch] = Field(
        None, description="observed_s: stage time spent watching the stage come to rest; "
                          "decided: pulses after which the predict rule decided; fallbacks: "
                          "pulses after which the window rule took over.")
    overshoot_m: float
    final_error_true_m: Optional[float] = Field(None, description="Simulated stage only.")
    held_error_true_m: Optional[float] = Field(
        None, description="Simulated stage only: the true error after hold_s with no drive.")
    held_error_m: Optional[float] = None
    hold_s: Optional[float] = Field(None, description="Simulated stage only: the no-drive "
                                                      "hold after the stop.")
    sensor_step_m: float
    seed: Optional[int] = Field(None, description="The simulated world's seed.")
    estimate_m: Optional[float] = Field(None, description="Where the controller stopped: "
                                        "the rest its watch predicted, or the mean of the "
                                        "last readings at rest.")
    estimate_sd_m: Optional[float] = Field(None, description="Its standard error (the watch's "
                                           "fit's, or noise rms over the root of the "
                                           "readings).")
    predicted_creep_m: Optional[float] = Field(None, description="The motion the model "
                                               "predicts still to come at the stop (signed, "
                                               "m): the watch's rest minus where its fit puts "
                                               "the stage now, or the model's spring-back left "
                                               "after a rest window.")
    b_final: Optional[dict[str, float]] = Field(None, description="The adaptive law's b "
                                                "per direction at the end.")
    b0: Optional[float] = None


class ControllerStatistics(Result):
    runs: int
    success_rate_10nm: float
    success_rate_20nm: float
    success_rate_10nm_held: Optional[float] = Field(
        None, description="Simulated stage only: the true error after the no-drive hold.")
    held_error_p95_m: Optional[float] = Field(None, description="Simulated stage only.")
    held_error_max_m: Optional[float] = Field(None, description="Simulated stage only.")
    success_rate_1step: float
    success_rate_2step: float
    success_rate_5nm: float
    success_rate_5nm_held: Optional[float] = Field(None, description="Simulated stage only.")
    success_rate_tolerance: Optional[float] = Field(
        None, description="Within each run's own stop tolerance (the true error on the "
                          "simulator).")
    success_rate_tolerance_held: Optional[float] = Field(None, description="Simulated stage "
                                                                           "only.")
    error_p99_m: float
    held_error_p99_m: Optional[float] = Field(None, description="Simulated stage only.")
    success_rate_1step_held: Optional[float] = Field(None, description="Simulated stage only.")
    error_p50_m: float
    error_p95_m: float
    error_max_m: float
    pulses_median: float
    pulses_p95: float
    settle_time_median_s: float
    settle_time_p95_s: float
    stop_reasons: dict[str, int]


class PositionStudyResult(Recorded):
    """``position --runs N``: statistics over seeds, per controller."""
    target_m: float
    runs: int
    seed0: int
    controllers: dict[str, ControllerStatistics]
    planning_s: Optional[float] = Field(None, description="Time spent planning (once per "
                                                          "controller, shared by the runs).")


class SweepResult(Recorded, Fragment):
    """Displacement against pulse width, and the fits of eqs. (2) and (3)."""
    amplitude_N: float
    stage: str
    pulses: int
    widths_s: list[float]
    mean_displacement_m: list[Optional[float]]
    std_displacement_m: list[Optional[float]]
    ci_half_m: list[Optional[float]]
    n: list[int]
    confidence: float
    b_stage: Optional[float] = None
    eq2_m: list[float]
    eq3_m: list[float]
    not_rested: int
    mean_displacement_positive_m: list[Optional[float]]
    mean_displacement_negative_m: list[Optional[float]]
    fit_min_displacement_m: float
    fit_widths_s: list[float]
    b_fit: Optional[float] = Field(None, description="b of X = b t^2 fitted to the widths "
                                                     "up to fit_max_width (m/s^2).")
    b_fit_se: Optional[float] = None
    b_fit_widths: Optional[int] = None
    b_fit_max_width_s: Optional[float] = None
    b_fit_error: Optional[str] = Field(None, description="Why b was not fitted.")
    b_scatter: Optional[float] = Field(None, description="Relative sd of X/t^2 about b_fit.")
    eq3_fit: Open
    departure_3pct_width_s: Optional[float] = None
    agreement_3pct_window_s: Optional[list[float]] = None
    departure_3pct_width_eq3_s: Optional[float] = None
    departure_3pct_width_fit_s: Optional[float] = None
    agreement_3pct_window_fit_s: Optional[list[float]] = None
    departure_10pct_width_s: Optional[float] = None
    agreement_10pct_window_s: Optional[list[float]] = None
    departure_10pct_width_eq3_s: Optional[float] = None
    departure_10pct_width_fit_s: Optional[float] = None
    agreement_10pct_window_fit_s: Optional[list[float]] = None
    mean_displacement_200ms_m: Optional[float] = None
    mean_displacement_200ms_interpolated: Optional[bool] = None


class IdentifyResult(Recorded, Fragment):
    """Friction identified: the stage experiment (steady-state) or a file (inverse dynamics)."""
    method: str
    params: dict[str, Optional[float]]
    intervals: dict[str, Interval]
    std: Optional[dict[str, Optional[float]]] = None
    scatter: Optional[dict[str, dict[str, float]]] = None
    directions: Optional[dict[str, Open]] = None
    notes: Optional[list[str]] = None
    steps_used: Optional[int] = None
    steps_rejected: Optional[int] = None
    simulated: Optional[Open] = Field(None, description="The simulated stage's truth (absent "
                                                        "on a real stage).")
    poorly_determined: list[str] = []
    model: Optional[str] = None
    processing: Optional[Open] = None
    relative_error_pct: Optional[float] = None
    residual_std_N: Optional[float] = None
    condition_number: Optional[float] = None
    samples_used: Optional[int] = None
    data: Optional[str] = None
    data_sha256: Optional[str] = None
    log_kind: Optional[str] = None
    stribeck: Optional[Open] = None
    gear_lead_G_rad_per_m: Optional[float] = None
    configurations: Optional[list[Open]] = None


class CreepFit(Result):
    load_N: float
    amplitude_m: Optional[float] = None
    alpha_per_s: Optional[float] = None


class PreslidingResult(Recorded, Fragment):
    """Static load tests and the fitted pre-sliding model."""
    params: dict[str, Optional[float]]
    intervals: dict[str, Interval]
    unloading_slopes_N_per_m: list[Optional[float]]
    creep: list[CreepFit]
    fit_quality: dict[str, Optional[float]]
    fitted_branches: Optional[list[Open]] = Field(None, description="The fitted model's "
                                                  "positions under the measured load "
                                                  "histories (loading, each unloading level).")
    sensor_noise_m: float
    within_twice_noise: bool
    breakaway_N: Optional[float] = None
    notes: list[str]
    not_determined: list[str]
    simulated: Optional[Open] = Field(None, description="Simulated stage only.")


class TrackResult(Recorded):
    """The motion log of an excitation followed by the P-P loop."""
    samples: int
    duration_s: float
    tracking_error_rms_m: float
    peak_force_N: float
    saturated_fraction: float
    stage: str
    samples_file: str


class BreakawayResult(Recorded, Fragment):
    """Breakaway force against dwell and direction, and the dwell law chosen held out."""
    stage: str
    trials: int
    law: str
    broke_away: int
    slides_raised: int
    ramp_rate_N_per_s: float
    fit: Open
    profile_static_friction_N: float
    augmented_model: Optional[str] = Field(None, description="The profile plus the measured "
                                                             "dwell law (YAML).")
