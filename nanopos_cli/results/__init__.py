"""The typed results of every command: what ``--json`` prints, summary.json holds, and
``nanopos schema`` publishes as JSON Schema."""

from __future__ import annotations

from typing import Union

from nanopos_cli.results.analysis import (
    BenchResult,
    CheckDeviceResult,
    DiagnoseResult,
    EmulateResult,
    PaperResult,
    PlotResult,
    RecoverResult,
    ReportResult,
    ValidateResult,
)
from nanopos_cli.results.base import DryRun, Result, SchemaResult
from nanopos_cli.results.campaign import CampaignResult, CommissionResult
from nanopos_cli.results.experiments import (
    BreakawayResult,
    IdentifyResult,
    PositionResult,
    PositionStudyResult,
    PreslidingResult,
    PulseResult,
    SweepResult,
    TrackResult,
)

# command -> the result types its --json prints (a dry run prints DryRun)
RESULTS: dict[str, tuple[type[Result], ...]] = {
    "pulse": (PulseResult, DryRun),
    "position": (PositionResult, PositionStudyResult, DryRun),
    "sweep": (SweepResult, DryRun),
    "identify": (IdentifyResult, DryRun),
    "presliding": (PreslidingResult, DryRun),
    "track": (TrackResult, DryRun),
    "breakaway": (BreakawayResult, DryRun),
    "campaign": (CampaignResult, DryRun),
    "commission": (CommissionResult, DryRun),
    "diagnose": (DiagnoseResult,),
    "validate": (ValidateResult,),
    "plot": (PlotResult,),
    "paper": (PaperResult,),
    "bench": (BenchResult,),
    "recover": (RecoverResult,),
    "report": (ReportResult,),
    "emulate": (EmulateResult,),
    "check-device": (CheckDeviceResult, DryRun),
    "schema": (SchemaResult,),
}


def _adapter(command: str):
    from pydantic import TypeAdapter
    types = RESULTS[command]
    return TypeAdapter(types[0] if len(types) == 1 else Union[types])


def schema(command: str) -> dict:
    """The JSON Schema of ``nanopos COMMAND --json``."""
    out = _adapter(command).json_schema()
    out["$schema"] = "https://json-schema.org/draft/2020-12/schema"
    out["title"] = f"nanopos {command} --json"
    return out


def typed(command: str, summary: dict) -> Result:
    """``summary`` as the command's result type; a key it does not declare, a missing field
    or a wrong type is an error (a result and its schema never drift apart).  With several
    types, the error shown is that of the type with the fewest."""
    from pydantic import ValidationError
    types = [t for t in RESULTS[command] if (t is DryRun) == ("dry_run" in summary)]
    errors = []
    for t in types:
        try:
            return t.model_validate(summary)
        except ValidationError as exc:
            errors.append((exc.error_count(), t.__name__, exc.errors()))
    _, name, errs = min(errors, key=lambda e: e[0])
    shown = "; ".join(f"{'.'.join(map(str, e['loc']))}: {e['msg']}" for e in errs[:5])
    raise TypeError(f"the {command} result does not match {name}: {shown}")
