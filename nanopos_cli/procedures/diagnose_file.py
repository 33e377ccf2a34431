"""diagnose on a measured file: the declared model's residuals, the effects it lacks, the error
before and after, on whichever record nanopos can read (motion logs, identify's friction points,
sweep's pulse records, the pulses inside a positioning run)."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from nanopos_cli.config.profile import StageProfile
from nanopos_cli.diagnose.augmented import augmented_profile
from nanopos_cli.diagnose.core import Diagnosis
from nanopos_cli.diagnose.signals import diagnosis_processing
from nanopos_cli.diagnose.tables import (
    diagnose_friction_points,
    diagnose_pulses,
    pulses_of_positioning,
)
from nanopos_cli.errors import DataError, SpecError
from nanopos_cli.io import data_files as dfmod
from nanopos_cli.io.records import sha256_of
from nanopos_cli.procedures.frames import Sink, noop
from nanopos_cli.procedures.identify_file import COMMAND_V_LIMIT

KINDS = ("motion", "steps", "pulses", "positioning")
COLUMNS = {"motion": dfmod.MOTION, "steps": dfmod.STEPS, "pulses": dfmod.PULSES,
           "positioning": dfmod.MOTION}
MIN_POSITIONING_PULSES = 12   # fewer moved pulses carry too little to select an effect from


def read_record(path: str | Path, kinds=KINDS):
    """A record diagnose can read, checked (columns, numbers, saturation); and its kind."""
    df = dfmod.read_table(str(path))
    kind = dfmod.kind_of(df, str(path))
    if kind not in kinds:
        raise SpecError(f"diagnose reads motion logs (time_s, position_m, force_N), friction "
                        f"points (speed_m_per_s, force_N, position_index), pulse records "
                        f"(width_s, displacement_m, force_N) or positioning runs; {path} is "
                        f"{kind!r}", field="--data")
    dfmod.check_numeric(df, COLUMNS[kind], str(path))
    if "command_V" in df:
        dfmod.check_saturation(df["command_V"].to_numpy(), "command_V", str(path),
                               COMMAND_V_LIMIT)
    return df, kind


@dataclass
class DiagnosisPlan:
    """What a diagnosis will read, checked before anything is written."""
    data: str
    validate: str | None
    kind: str
    df: object
    dfv: object
    profile: StageProfile | None
    hints: dict

    def resolved(self) -> dict:
        return {"data": self.data, "validate": self.validate, "record": self.kind,
                "hints": self.hints, "stage": self.profile.name if self.profile else None}


def split_record(df, fraction: float):
    """A motion log cut in two at the change of direction (or start or stop) nearest to
    ``fraction`` of its duration: the part before to fit, the part after to validate, its
    time from 0 (an effect of the time since a record's start describes that record only)."""
    t = df["time_s"].to_numpy(float)
    q = df["position_m"].to_numpy(float)
    v = np.gradient(q, t)
    moving = np.abs(v) > 0.02 * np.max(np.abs(v))
    state = np.where(moving, np.sign(v), 0.0)
    changes = np.flatnonzero(state[1:] != state[:-1]) + 1
    if len(changes) == 0:
        raise DataError("--split: the record never changes direction or stops; nothing to cut "
                        "at")
    target = t[0] + fraction * (t[-1] - t[0])
    cut = int(changes[np.argmin(np.abs(t[changes] - target))])
    if min(cut, len(t) - cut) < 0.1 * len(t):
        raise DataError(f"--split {fraction}: the nearest change of motion leaves less than a "
                        f"tenth of the record on one side")
    rest = df.iloc[cut:].reset_index(drop=True).copy()
    rest["time_s"] = rest["time_s"] - rest["time_s"].iloc[0]
    return df.iloc[:cut].reset_index(drop=True), rest, float(t[cut] - t[0])


def plan_diagnosis(data: str | Path, validate: str | Path | None = None,
                   profile: StageProfile | None = None,
                   split: float | None = None) -> DiagnosisPlan:
    """Read and check ``data`` (and ``validate``, a second motion log for the error with the
    parameters fixed, or ``split``: the record's part after that fraction of its duration
    held out as the second record).  With ``profile`` (the declared model) the screw lead and
    the motor revolution are tried as periods, and the report carries the augmented profile."""
    if split is not None and validate is not None:
        raise SpecError("--split and --validate: give one second record", field="--split")
    if split is not None and not 0.1 <= split <= 0.9:
        raise SpecError(f"--split {split}: a fraction of the record between 0.1 and 0.9",
                        field="--split")
    # a shipped record by name (emps) from any folder
    data = dfmod.resolve_data(data)
    validate = dfmod.resolve_data(validate) if validate is not None else None
    df, kind = read_record(data)
    if kind == "positioning":
        df = pulses_of_positioning(df)
        if len(df) < MIN_POSITIONING_PULSES:
            raise DataError(f"{data}: a positioning run with {len(df)} pulses: too few to "
                            f"diagnose (need >= {MIN_POSITIONING_PULSES}); diagnose a sweep "
                            f"instead")
    dfv = None
    if validate is not None:
        if kind != "motion":
            raise SpecError("--validate works with motion logs", field="--validate")
        dfv, _ = read_record(validate, ("motion",))
    if split is not None:
        if kind != "motion":
            raise SpecError("--split works with motion logs", field="--split")
        df, dfv, at_s = split_record(df, split)
        validate = f"{data} after {at_s:.6g} s"
    hints = {}
    if profile is not None:
        hints["periods_m"] = [profile.drive.lead, profile.drive.lead / profile.drive.gear_ratio]
    return DiagnosisPlan(str(data), str(validate) if validate else None, kind, df, dfv,
                         profile, hints)


def run_diagnosis(plan: DiagnosisPlan, cutoff_Hz: float | None = None,
                  sink: Sink = noop) -> dict:
    """The diagnosis of a plan's record; residuals go to ``sink``."""
    if plan.kind == "motion":
        summary = _motion(plan.df, plan.dfv, plan.hints, cutoff_Hz, sink)
        if plan.profile is not None:
            summary["augmented_profile"] = augmented_profile(plan.profile,
                                                             summary["profile_fragment"])
    else:
        summary = _table(plan.df, plan.kind, plan.profile, plan.hints, plan.data, sink)
    summary.update(data=plan.data, data_sha256=sha256_of(plan.data))
    return summary


def _motion(df, dfv, hints, cutoff_Hz, sink) -> dict:
    proc = diagnosis_processing()
    if cutoff_Hz is not None:
        proc = dataclasses.replace(proc, cutoff_Hz=cutoff_Hz)
    d = Diagnosis(processing=proc, hints=hints).fit(df["time_s"].to_numpy(),
                                                    df["position_m"].to_numpy(),
                                                    df["force_N"].to_numpy())
    summary = d.report()
    if dfv is not None:
        v = summary["validation"] = d.validate(dfv["time_s"].to_numpy(),
                                               dfv["position_m"].to_numpy(),
                                               dfv["force_N"].to_numpy())
        # a second record is the figure that counts: the fit's own record flatters it
        summary["headline"] = {"record": "validation", "rms_before": v["rms_before"],
                               "rms_after": v["rms_after"]}
    else:
        summary["headline"] = {"record": "estimation (held out)",
                               "rms_before": summary["heldout_rms_before"],
                               "rms_after": summary["heldout_rms_after"]}
    s = d.signals_
    sink({"time_s": s.t, "position_m": s.q, "velocity_m_per_s": s.v, "force_N": s.f,
          "residual_before_N": d.residual_before_, "residual_after_N": d.residual_after_})
    summary["processing"] = proc.__dict__
    return summary


def _table(df, kind, profile, hints, data, sink) -> dict:
    if kind == "steps":
        summary = diagnose_friction_points(df, hints)
    else:
        if profile is None:
            from nanopos_cli.config.loading import load_profile
            profile = load_profile("paper").model
        summary = diagnose_pulses(df, profile, hints)
    r0, r1 = summary.pop("_residual_before"), summary.pop("_residual_after")
    unit = "N" if summary["quantity"] == "force_N" else "log"
    sink({f"residual_before_{unit}": r0, f"residual_after_{unit}": r1})
    return summary
