"""nanopos emulate: a virtual stage speaking the serial protocol, for tests and dry runs."""

from __future__ import annotations

from typing import Optional

import typer

from nanopos_cli.cli import options as o

app = typer.Typer()


@app.command(help="A virtual stage controller on a pseudo-terminal (or a localhost TCP port), "
                  "speaking nanopos's serial protocol, backed by the simulator of a stage "
                  "profile.  Prints the address to connect to on its first line and serves "
                  "until SIGTERM or SIGINT.\n\n"
                  "Example: `nanopos emulate --stage paper-ripple` then, in another shell, "
                  "`nanopos position --target 10um --backend /dev/pts/N`")
def emulate(stage: Optional[str] = typer.Option("paper", help=o.STAGE_HELP),
            seed: int = typer.Option(0, help="Seed of the simulated world (a host that opens "
                                             "a run re-seeds it through the sim channel)."),
            tcp: Optional[int] = typer.Option(None, "--tcp", help="Serve on 127.0.0.1:PORT "
                                                                  "(0: a free port)."),
            speed: float = typer.Option(float("inf"), help="Stage seconds per wall second "
                                                            "(inf: operations end at once)."),
            sim_channel: bool = typer.Option(True, "--sim-channel/--no-sim-channel",
                                             help="Answer the simulator channel (re-seed, "
                                                  "truth); off, it behaves like hardware."),
            drop: float = typer.Option(0.0, help="Fault injection: probability of a lost "
                                                 "reply."),
            corrupt: float = typer.Option(0.0, help="Probability of a garbled reply."),
            delay: Optional[str] = typer.Option(None, help='Every reply late by, e.g. "50ms".'),
            fault_after: int = typer.Option(0, help="The Nth motion operation ends half-way "
                                                    "on a device fault."),
            stuck: bool = typer.Option(False, "--stuck", help="The axis does not move."),
            disconnect_after: int = typer.Option(0, help="Stop answering after N requests."),
            fault_seed: int = typer.Option(0, help="Seed of the random faults."),
            misread: list[str] = typer.Option([], help="Misread the protocol page one way, "
                                                       "to see `nanopos check-device` catch it "
                                                       "(repeatable): time-base, hold-off, "
                                                       "track-reference, session-cache, "
                                                       "limits."),
            json_out: bool = typer.Option(False, "--json", help="Print the address as a JSON "
                                                                "line ({address, stage, seed, "
                                                                "transport}).")):
    import signal
    import sys
    import threading

    from nanopos_cli.backends.emulator import Device, Faults
    from nanopos_cli.backends.emulator_server import PtyEndpoint, serve, serve_tcp
    from nanopos_cli.config.loading import load_profile
    faults = Faults(drop, corrupt, o.quantity(delay, "time", "--delay") or 0.0, fault_after,
                    stuck, disconnect_after, fault_seed)
    device = Device(load_profile(stage).model, seed, speed=speed, sim_channel=sim_channel,
                    faults=faults, misread=tuple(misread))
    # the simulator's kernels loaded before the address is out: the first operation is
    # simulated as fast as the rest (loading them then took over a second on a busy machine,
    # longer than a host waits for its next reply)
    from nanopos_cli.backends.sim_compile import compile_all
    compile_all()
    stop = threading.Event()
    for sig in (signal.SIGTERM, signal.SIGINT):
        signal.signal(sig, lambda *_: stop.set())

    def announce(address: str) -> None:
        if json_out:                 # one line: a script reads it, then the emulator serves
            import json

            from nanopos_cli.results import typed
            address = json.dumps(typed("emulate", {
                "address": address, "stage": stage, "seed": seed,
                "transport": "tcp" if tcp is not None else "pty"}).summary())
        sys.stdout.write(address + "\n")
        sys.stdout.flush()

    if tcp is not None:
        return serve_tcp(device, tcp, stop, lambda port: announce(f"socket://127.0.0.1:{port}"))
    endpoint = PtyEndpoint()
    announce(endpoint.address)
    try:
        serve(device, endpoint, stop)
    finally:
        endpoint.close()
