"""The results of the commands that analyse files and runs: diagnose, validate, plot, paper,
bench, recover; and the emulator's address."""

from __future__ import annotations

from typing import Optional

from pydantic import Field

from nanopos_cli.results.base import Fragment, Open, Recorded, Result


class DiagnoseResult(Recorded, Fragment):
    """The declared model's residuals on a record, the effects it lacks (chosen held out),
    and the error before and after.  A motion log, friction points or a pulse record."""
    record: Optional[str] = Field(None, description="friction_points or pulse_record (a "
                                                    "table); absent for a motion log.")
    quantity: Optional[str] = None
    samples: int
    rms_before: float
    rms_after: float
    heldout_rms_before: float
    heldout_rms_after: float
    rms_before_m: Optional[float] = None
    rms_after_m: Optional[float] = None
    declared_model: Open
    final_model: Open
    declared: Optional[Open] = None
    effects: list[Open] = Field(description="Effects accepted, in the order chosen, each with "
                                            "its parameters and the held-out error after it.")
    best_rejected: Optional[Open] = None
    selection: Open
    attribution: Optional[list[Open]] = None
    attribution_after: Optional[list[Open]] = None
    structured: Optional[bool] = Field(None, description="Structure left that no effect "
                                                         "describes: by the learner or by the "
                                                         "attribution (structured_by).")
    structured_by: Optional[list[str]] = None
    learner_heldout_explained_fraction: Optional[dict[str, float]] = Field(
        None, description="The share of the model's held-out squared error a flexible "
                          "learner removes, beside the declared model (before) and the final "
                          "one (after).")
    learner: Optional[Open] = None
    transferable_model: Optional[Open] = Field(None, description="The stage's effects "
                                                                 "refitted without the "
                                                                 "record-bound drifts: the "
                                                                 "augmented profile and "
                                                                 "--validate use it.")
    headline: Optional[Open] = Field(None, description="The figure that counts: the "
                                                       "validation record's when there is one.")
    remaining_structure: bool = Field(description="True when the residual is still "
                                                  "structured after the effects found.")
    ljung_box_p: Optional[float] = None
    speed_anova_p: Optional[float] = None
    direction_t_p: Optional[float] = None
    time_trend_p: Optional[float] = None
    note: Optional[str] = None
    structure_before: Optional[Open] = None
    structure_after: Optional[Open] = None
    reversals: Optional[Open] = None
    rest: Optional[Open] = None
    processing: Optional[Open] = None
    data_driven: Optional[Open] = None
    not_in_library: Optional[dict[str, str]] = None
    validation: Optional[Open] = None
    augmented_model: Optional[str] = None
    data: str
    data_sha256: str
    validate_record: Optional[str] = Field(None, alias="validate",
                                           description="The --validate record, if any.")


class ValidateResult(Result):
    """A spec or stage profile, valid, resolved in SI units."""
    file: str
    valid: bool
    sha256: str
    resolved: Open
    stage_profile: Optional[Open] = None
    stage_provenance: Optional[dict[str, Optional[str]]] = None


class PlotResult(Result):
    plots: list[str]


class Claim(Result):
    claim: str
    nanopos: str
    agrees: bool


class PaperResult(Result):
    """The paper's figures and claims, reproduced on the simulated stages."""
    figures: dict[str, list[str]]
    claims: list[Claim]
    runs: int
    wall_s: float
    run_dir: str = Field(description="The reproduction's own folder under --out: its runs, "
                                     "figures, claims.md and claims.json")


class BenchWorkload(Result):
    simulated_s: float
    wall_s: float
    realtime_factor: float
    pulses: int
    pulses_per_second: float
    realtime_factor_pulses: float
    realtime_factor_position: float
    realtime_factor_position_active: float
    realtime_factor_position_simulator: float
    position_runs: int
    realtime_factor_hold: float


class BenchResult(Result):
    """The simulator's speed: simulated seconds per wall second, pulses per second."""
    realtime_factor_integrated: float
    realtime_factor_macro: float
    pulses_per_second_integrated: float
    pulses_per_second_macro: float
    integrated: BenchWorkload
    macro: BenchWorkload
    repeats: int
    kernel_start_s: float
    sweep_pulses: Optional[int] = None
    sweep_wall_s: Optional[float] = None
    serial_round_trips_per_second: Optional[float] = Field(
        None, description="Round trips per second over a pseudo-terminal (--serial).")
    serial_position_round_trips: Optional[int] = None
    position_wall_s_serial: Optional[float] = None
    position_wall_s_sim: Optional[float] = None
    serial_overhead_fraction: Optional[float] = None
    campaign_runs: Optional[int] = Field(None, description="Runs of the --campaign timing.")
    campaign_runs_per_second_1_process: Optional[float] = None
    campaign_runs_per_second_2_processes: Optional[float] = None
    campaign_runs_per_second_dask_1_workers_first: Optional[float] = None
    campaign_runs_per_second_dask_1_workers: Optional[float] = None
    campaign_runs_per_second_dask_2_workers_first: Optional[float] = None
    campaign_runs_per_second_dask_2_workers: Optional[float] = None
    campaign_run_wall_s: Optional[float] = None
    campaign_scheduler_overhead_per_run: Optional[float] = None
    dask_task_round_trip_s: Optional[float] = None
    campaign_task_overhead_per_run: Optional[float] = None
    campaign_same_results: Optional[bool] = None


class RecoverResult(Result):
    """What a killed run left, turned into its files and marked aborted."""
    status: str
    command: Optional[str] = None
    rows: int
    columns: list[str]
    was: Optional[str] = None
    run_dir: str
    samples_file: Optional[str] = None


class EmulateResult(Result):
    """The emulator serving: where to connect."""
    address: str
    stage: str
    seed: int
    transport: str


class DeviceCheck(Result):
    name: str
    passed: bool
    detail: str
    section: str = Field(description="The section of docs/protocol.md the check tests.")
    skipped: bool = Field(False, description="The device could not show it here (passed).")


class CheckDeviceResult(Result):
    """The conformance suite of docs/protocol.md against a device: a verdict per check."""
    passed: bool
    checks: list[DeviceCheck]
    device: dict[str, str] = Field(description="The device's `id` reply.")
    stage: str
    failed: list[str]
    skipped: list[str]
    wall_s: float


class ReportResult(Result):
    """The HTML page of a run directory."""
    report: str
    run_dir: str
    bytes: int
