"""The one runner of the experiment commands: plan (refused before anything moves), dry run,
open what the experiment runs on, record, run with progress, finish, show.  A command
declares its experiment and how it is shown; this module does the rest, once."""

from __future__ import annotations

import time
from contextlib import contextmanager
from dataclasses import dataclass
from typing import Any, Callable, Optional

from nanopos_cli.cli.output import finish, printable, recording, show, show_plan


@dataclass(frozen=True)
class Command:
    """How one experiment command shows and records its result."""
    experiment: Any                         # procedures.experiment.Experiment
    report: Callable[[dict], None]          # the human report (stderr)
    plot: Optional[str] = None              # io.plots function of its --plot
    fragment: Optional[tuple[str, str]] = None   # profile fragment: file name, comment
    tables: tuple[str, ...] = ()            # result keys written as tables
    drop: tuple[str, ...] = ()              # bulky result keys neither shown nor written
    status: Optional[Callable[[Any], str]] = None  # a status line instead of a progress bar
    one_operation: bool = False             # an interrupted run repeats its one operation
    after: Optional[Callable[[Any, dict, Any], None]] = None   # (run writer, result, prep)


def plain_plan(plan) -> Any:
    """A plan as plain data (what --dry-run prints and spec.resolved.json records)."""
    return plan.shown() if hasattr(plan, "shown") else printable(plan)


@contextmanager
def _progress(command: Command, plan, json_out: bool):
    from nanopos_cli.cli import render
    exp = command.experiment
    if command.status is not None:
        with render.err.status(command.status(plan)):
            yield lambda info: None
    elif exp.work is not None:
        label, total = exp.work(plan)
        with render.progress_bar(label, total) as prog:
            yield prog
    else:
        with render.live_status(enabled=not json_out) as status:
            yield status


def execute(command: Command, prep, dry_run: bool, json_out: bool, resume=None,
            workers: int | None = None, plan=None, resume_options: dict | None = None,
            **resolved) -> dict:
    """Run ``command``'s experiment for the prepared spec and show its result."""
    from nanopos_cli.procedures.experiment import opened
    exp = command.experiment
    spec, profile = prep.spec, prep.profile
    plan = plan if plan is not None else exp.plan(spec, profile)   # refused here
    if dry_run:
        return show_plan(exp.kind, plain_plan(plan), json_out)
    done = None
    if resume is not None and exp.resume is not None:
        from nanopos_cli.io.records import read_journal
        done = exp.resume(read_journal(resume), plan=plan, **(resume_options or {}))
    with opened(exp, plan, profile, spec.backend, spec.seed, workers) as target, \
            recording(exp.kind, prep, target.identity, resume, plan=plain_plan(plan),
                      **resolved) as rw:
        if command.one_operation:
            rw.restart_journal()
        elif getattr(done, "journal_rows", None) is not None:
            rw.keep_rows(done.journal_rows)      # a cut operation's rows: measured again
        t0 = time.perf_counter()
        with _progress(command, plan, json_out) as progress:
            result = exp.run(plan, target, rw.append, progress, done)
        result["wall_s"] = time.perf_counter() - t0
        if command.after is not None:
            command.after(rw, result, prep)
        finish(rw, result, command.fragment, command.tables, command.drop)
    plot = None
    if spec.output.plot and command.plot:
        from nanopos_cli.io import plots
        plot = getattr(plots, command.plot)
    show(exp.kind, result, json_out, command.report, plot, prep.provenance)
    return result
