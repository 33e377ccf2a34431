"""identify --data: friction from a measured file, whatever kind of log it is.

Motion logs (time_s, position_m, force_N) by inverse dynamics; steady-state logs (time_s,
voltage_V, current_A) through their steady steps; step tables (speed_m_per_s, force_N,
position_index), with a ``configuration`` column by the paper's element-by-element procedure.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

from nanopos_cli.config.params import drive_params
from nanopos_cli.config.profile import StageProfile
from nanopos_cli.errors import SpecError
from nanopos_cli.estimators.friction import element_contributions
from nanopos_cli.estimators.inverse_dynamics import InverseDynamics, Processing
from nanopos_cli.estimators.steady_log import points_from_log
from nanopos_cli.estimators.steps import analyse_steps, poorly_determined
from nanopos_cli.io import data_files as dfmod
from nanopos_cli.io.records import sha256_of

COMMAND_V_LIMIT = 10.0     # the EMPS drive's +-10 V command range: beyond it, saturated


def processing_of(name: str, cutoff_Hz: float | None = None,
                  decimate: int | None = None) -> Processing:
    if name not in ("default", "published"):
        raise SpecError("default or published", field="--processing")
    proc = Processing.published() if name == "published" else Processing()
    if cutoff_Hz is not None:
        proc = dataclasses.replace(proc, cutoff_Hz=cutoff_Hz)
    if decimate is not None:
        if decimate < 1:
            raise SpecError("must be at least 1", field="--decimate")
        proc = dataclasses.replace(proc, decimate=decimate)
    return proc


def identify_file(path: str | Path, profile: StageProfile, model: str = "symmetric",
                  processing: Processing | None = None, stribeck: str = "auto") -> dict:
    """The friction parameters of a measured file, with intervals and provenance.  ``profile``
    gives the drive (steady-state logs and configurations are referred to the slide)."""
    path = dfmod.resolve_data(path)          # a shipped record by name (emps) from any folder
    df = dfmod.read_table(str(path))
    kind = dfmod.kind_of(df, str(path))
    if kind == "motion":
        out = _motion(df, str(path), model, processing or Processing())
    elif kind == "steps" and "configuration" in df:
        out = _configurations(df, str(path), profile)
    elif kind == "steps":
        dfmod.check_numeric(df, dfmod.STEPS, str(path))
        out = analyse_steps(_step_rows(df), [], stribeck)
    else:
        dfmod.check_numeric(df, dfmod.STEADY, str(path))
        dfmod.check_saturation(df["current_A"].to_numpy(), "current_A", str(path))
        rows, _rej = points_from_log(df["time_s"], df["voltage_V"], df["current_A"],
                                     df["position_m"] if "position_m" in df else None,
                                     drive_params(profile))
        out = analyse_steps([dict(r, steady=True) for r in rows], [], stribeck)
    out["poorly_determined"] = poorly_determined(out["params"], out["intervals"])
    out.update(data=str(path), data_sha256=sha256_of(path), log_kind=kind)
    return out


def _motion(df, path: str, model: str, proc: Processing) -> dict:
    dfmod.check_numeric(df, dfmod.MOTION, path)
    if "command_V" in df:
        dfmod.check_saturation(df["command_V"].to_numpy(), "command_V", path,
                               limit=COMMAND_V_LIMIT)
    est = InverseDynamics(model, proc).fit(df["time_s"].to_numpy(), df["position_m"].to_numpy(),
                                           df["force_N"].to_numpy())
    return est.summary()


def _step_rows(df) -> list[dict]:
    rows = df.to_dict("records")
    for r in rows:
        r["steady"] = bool(r.get("steady", True))
    return rows


def _configurations(df, path: str, profile: StageProfile) -> dict:
    """The element-by-element procedure: friction of each configuration and the contribution
    of each added element, referred to the motor axis."""
    dfmod.check_numeric(df, dfmod.STEPS, path)
    G = drive_params(profile).G_rad_per_m
    configs = element_contributions([r for r in _step_rows(df) if r["steady"]], G)
    last = configs[-1]
    return {"method": "element-by-element", "gear_lead_G_rad_per_m": G,
            "configurations": configs,
            "params": {"coulomb_friction_N": last["coulomb_friction_N"],
                       "viscous_Ns_per_m": last["viscous_Ns_per_m"]},
            "intervals": last["intervals"]}
