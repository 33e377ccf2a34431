"""nanopos check-device: the conformance suite of docs/protocol.md against a device."""

from __future__ import annotations

from typing import Optional

import typer

from nanopos_cli.cli import options as o

app = typer.Typer()


@app.command(name="check-device",
             help="Run the conformance suite of docs/protocol.md against a device: framing "
                  "and checksums, error replies, the reply cache across retries and sessions, "
                  "flags, limits, BUSY, the watchdog, stop, the capture's time base and "
                  "rates, the drive state after each operation, and track's reference.  One "
                  "line per check, with the page's section for each failure; exit 0 only when "
                  "all pass.  The moves are small and within the stage profile's limits "
                  "(--dry-run lists them).\n\n"
                  "Example: `nanopos check-device --backend /dev/ttyUSB0 --stage paper`")
def check_device(backend: str = typer.Option(..., help="The device's serial address: "
                                                       "/dev/ttyUSB0, socket://HOST:PORT, or "
                                                       "what `nanopos emulate` prints."),
                 stage: Optional[str] = typer.Option("paper", help=o.STAGE_HELP),
                 dry_run: bool = typer.Option(False, "--dry-run", help="List the checks and "
                                              "the moves they make; nothing is sent."),
                 json_out: o.Json = False):
    import time

    from nanopos_cli.cli import render
    from nanopos_cli.config.loading import load_profile
    from nanopos_cli.procedures import conformance
    profile = load_profile(stage).model
    if dry_run:
        from nanopos_cli.cli.output import show_plan
        return show_plan("check-device", conformance.plan(profile), json_out)
    from nanopos_cli.backends.factory import is_url
    from nanopos_cli.backends.link import checked, open_link
    from nanopos_cli.errors import SpecError
    if not is_url(backend):
        raise SpecError(f"backend {backend!r}: the address of a device (/dev/ttyUSB0, "
                        f"socket://HOST:PORT)", field="backend")
    t0 = time.perf_counter()
    link = open_link(backend, strict=False)     # the suite's own checks judge the session
    try:
        ident = checked(link.transact("id"), "id").values
        with render.progress_bar("checks", len(conformance.CHECKS),
                                 enabled=not json_out) as progress:
            checks = conformance.run_checks(link, profile, progress)
    finally:
        link.close()
    summary = {"passed": all(c.passed for c in checks),
               "checks": [c.__dict__ for c in checks], "device": dict(ident),
               "stage": profile.name, "failed": [c.name for c in checks if not c.passed],
               "skipped": [c.name for c in checks if c.skipped],
               "wall_s": time.perf_counter() - t0}
    if json_out:
        render.emit_json(summary, "check-device")
    else:
        _report(render, summary)
    if not summary["passed"]:
        raise typer.Exit(1)


def _report(render, s: dict) -> None:
    for c in s["checks"]:
        mark = "skip" if c["skipped"] else ("pass" if c["passed"] else "FAIL")
        where = "" if c["passed"] else f"  (see {c['section']})"
        render.err.print(f"{mark:4}  {c['name']:13} {c['detail']}{where}", markup=False,
                         soft_wrap=True)
    n = len(s["checks"])
    verdict = "conforms" if s["passed"] else f"does not conform: {', '.join(s['failed'])}"
    render.err.print(f"{s['device'].get('name', 'device')}: {n - len(s['failed'])} of {n} "
                     f"checks pass ({len(s['skipped'])} skipped); {verdict}", markup=False)
