"""The one place a command's results are recorded and shown: the run directory (spec, resolved
spec, journal, tables, profile fragments, summary), then JSON on stdout or the report on
stderr, with the stage profile file that was used."""

from __future__ import annotations

from contextlib import contextmanager
from typing import TYPE_CHECKING

from nanopos_cli.cli import render

if TYPE_CHECKING:
    from nanopos_cli.io.records import RunWriter


@contextmanager
def recording(command: str, prep, identity: dict, resume=None, **resolved):
    """A RunWriter for a prepared experiment (created only once the plan has passed), or the
    reopened one of the interrupted run in ``resume``."""
    from nanopos_cli.io.records import RunWriter
    spec = prep.spec
    if resume is not None:
        with RunWriter.reopen(resume, tuple(spec.output.formats)) as rw:
            yield rw
        return
    with RunWriter(spec.output.dir, command, spec_text=prep.spec_text,
                   resolved=prep.resolved(**resolved), identity=identity, seed=spec.seed,
                   formats=tuple(spec.output.formats)) as rw:
        yield rw


def finish(rw: RunWriter, summary: dict, fragment: tuple[str, str] | None = None,
           tables: tuple[str, ...] = (), drop: tuple[str, ...] = ()) -> dict:
    """Write the summary's tables and its profile fragment (``fragment``: file name and
    comment), drop bulky keys, and close the run."""
    for name in tables:
        rw.table(name, summary.pop(name))
    for name in drop:
        summary.pop(name, None)
    summary["run_dir"] = str(rw.dir)
    if fragment is not None and summary.get("profile_fragment"):
        path = rw.fragment(fragment[0], fragment[1], summary["profile_fragment"])
        summary["profile_fragment_file"] = str(path)
    rw.finish(summary)
    return summary


def show(command: str, summary: dict, json_out: bool, report, plot_fn=None,
         provenance: dict | None = None):
    """Plots (when asked), then JSON on stdout (checked against the command's result type),
    or the report on stderr."""
    run_dir = summary.get("run_dir")
    if plot_fn is not None:
        summary["plots"] = [str(p) for p in plot_fn(run_dir)]
    if json_out:
        render.emit_json(summary, command)
        return
    if provenance and provenance.get("stage_file"):
        render.err.print(f"stage: {provenance['stage']} ({provenance['stage_source']} profile "
                         f"{provenance['stage_file']})")
    report(summary)
    if run_dir:
        extra = f"  plot: {summary['plots'][0]}" if summary.get("plots") else ""
        render.err.print(f"run: {run_dir}{extra}")


def printable(obj):
    """A plan as plain data: dataclasses as dicts, without the fields marked internal (the
    model objects a plan carries for the run, such as the controller's rest model)."""
    import dataclasses
    if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        return {f.name: printable(getattr(obj, f.name)) for f in dataclasses.fields(obj)
                if not f.metadata.get("internal")}
    if isinstance(obj, dict):
        return {k: printable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [printable(v) for v in obj]
    return obj


def show_plan(command: str, plan, json_out: bool) -> None:
    """--dry-run: the plan, checked against the limits; nothing moved, nothing written."""
    plan = printable(plan)
    if json_out:
        return render.emit_json({"dry_run": True, "plan": plan}, command)
    render.err.print("dry run: the plan passed every limit check; nothing moved")
    for line in _plan_lines(plan, "  "):
        render.err.print(line)


def _plan_lines(d: dict, indent: str) -> list[str]:
    """A plan as indented lines, numbers to 6 significant digits (SI, as the keys say)."""
    def value(v):
        if isinstance(v, float):
            return f"{v:.6g}"
        if isinstance(v, list):
            return "[" + ", ".join(value(x) for x in v[:12]) + (", ..." if len(v) > 12 else "") + "]"
        return str(v)
    out = []
    for k, v in d.items():
        if isinstance(v, dict) and v:
            out.append(f"{indent}{k}:")
            out += _plan_lines(v, indent + "  ")
        else:
            out.append(f"{indent}{k}: {value(v)}")
    return out
