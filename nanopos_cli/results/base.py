"""What every command's ``--json`` summary shares: the model base (no field beyond those
declared), the run directory and plots a recorded run adds, and the dry run's plan."""

from __future__ import annotations

from typing import Any, Literal, Optional

from pydantic import BaseModel, ConfigDict, Field

Open = dict[str, Any]          # a mapping whose keys depend on the data (fits, fragments)
Interval = Optional[list[Optional[float]]]   # [low, high] at 95 %, or None when undetermined


class Result(BaseModel):
    """A command's summary: every field declared, none added on the way (a renamed field is
    a validation error, not a silent new key)."""
    model_config = ConfigDict(extra="forbid", populate_by_name=True, defer_build=True)

    def summary(self) -> dict:
        """The summary as JSON data: what ``--json`` prints and summary.json holds."""
        return self.model_dump(mode="json", exclude_unset=True, by_alias=True)


class Recorded(Result):
    """A result written to a run directory."""
    run_dir: Optional[str] = Field(None, description="The run directory of this result.")
    plots: Optional[list[str]] = Field(None, description="PNG files written (with --plot).")
    wall_s: Optional[float] = Field(None, description="Wall time of the run.")


class DryRun(Result):
    """``--dry-run``: the plan, checked against the limits; nothing moved, nothing written."""
    dry_run: Literal[True]
    plan: Open = Field(description="The plan in SI units, as the run would execute it.")


class Fragment(Result):
    """What an identification adds to a stage profile (written as a YAML fragment)."""
    profile_fragment: Optional[Open] = Field(
        None, description="Stage-profile fields with their units, as in a profile file.")
    profile_fragment_file: Optional[str] = Field(None, description="The fragment's YAML file.")


class SchemaResult(Result):
    """``nanopos schema --json``: the JSON Schema of each command's --json output."""
    commands: dict[str, Open]
