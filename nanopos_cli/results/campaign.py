"""The results of campaign and commission."""

from __future__ import annotations

from typing import Any, Optional

from pydantic import Field

from nanopos_cli.results.base import Interval, Open, Recorded, Result
from nanopos_cli.results.experiments import ControllerStatistics


class CampaignResult(Recorded):
    """A base experiment over a design of fields and seeds: the figures of merit per point."""
    points: list[dict[str, Any]] = Field(description="One row per design point: its field "
                                                     "values and the statistics of its runs.")
    runs: int
    new_runs: int
    wall_s: float
    runs_per_second: float
    executor: str
    workers: Optional[int] = None
    factors: list[str]
    base: str
    figures: list[str]
    results_file: str


class CommissionStep(Result):
    name: str
    run_dir: Optional[str] = None
    result: Optional[Open] = None
    skipped: Optional[str] = None


class CommissionCheck(Result):
    target_m: float
    runs: int
    seed0: int
    commissioned: ControllerStatistics
    true_profile: Optional[ControllerStatistics] = None


class CommissionResult(Recorded):
    """A stage profile commissioned from a draft, step by step, and a positioning check."""
    profile_file: str
    params: dict[str, Optional[float]]
    intervals: dict[str, Interval]
    steps: list[CommissionStep]
    check: Optional[CommissionCheck] = None
    wall_s: float
