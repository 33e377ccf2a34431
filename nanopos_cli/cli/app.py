"""nanopos command line: the typer app, its commands (cli/experiments.py, cli/analysis.py), and
``main``, which maps errors to one line and an exit code."""

from __future__ import annotations

import functools
import os
import signal
import sys

import typer

from nanopos_cli import __version__
from nanopos_cli.cli import analysis, campaign, commission, device, emulate, experiments
from nanopos_cli.errors import BackendError, NanoposError, StorageError, Terminated

ROOT_OPTIONS = {"--version": "print the version and exit",
                "--debug": "on an error, print the traceback too (nanopos --debug sweep ...)"}

# the root has no option typer parses (its --help is answered in _root_options): a parsed
# root option makes typer import pydantic to coerce it, for every command's --help too
app = typer.Typer(add_completion=False, pretty_exceptions_enable=False,
                  rich_markup_mode=None, context_settings={"help_option_names": []},
                  help="nanopos: nanometre positioning of friction-limited stages.\n\n"
                       "Example: `nanopos position --target 10um`\n\n"
                       "Before the command: " + "; ".join(f"{k}: {v}" for k, v in
                                                          ROOT_OPTIONS.items()) + ".")

EXIT_RUNTIME = 1        # the stage failed: a fault, a lost connection (stopped first)
EXIT_INPUT = 2          # usage and input errors: nothing moved, nothing written
EXIT_INTERRUPTED = 130  # Ctrl-C: the run directory keeps what was measured
EXIT_TERMINATED = 143   # SIGTERM: the same


DEBUG = {"on": False}


def _root_options(argv: list[str]) -> list[str]:
    """Take --version and --debug from before the command.  They are read here, not declared
    to typer: a root option typer parses makes every command's --help import pydantic."""
    rest = list(argv)
    if rest in ([], ["--help"]):
        _root_help()
    while rest and rest[0] in ROOT_OPTIONS:
        if rest.pop(0) == "--version":
            sys.stdout.write(f"nanopos {__version__}\n")
            sys.exit(0)
        DEBUG["on"] = True
    return rest


def _root_help() -> None:
    command = typer.main.get_command(app)
    with command.context_class(command, info_name="nanopos") as ctx:
        sys.stdout.write(command.get_help(ctx) + "\n")
    sys.exit(0)


class Interrupted(Exception):
    """Ctrl-C or SIGTERM inside a command, taken before typer turns it into an exit code of
    its own."""

    def __init__(self, terminated: bool = False):
        super().__init__()
        self.terminated = terminated


def _on_signal(signum, _frame) -> None:
    """The first SIGINT or SIGTERM interrupts the command (the stage is stopped, the run
    kept); any later one is ignored while that happens: one signal is always enough."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_IGN)
    raise Terminated() if signum == signal.SIGTERM else KeyboardInterrupt()


def _take_signals() -> None:
    for sig in (signal.SIGINT, signal.SIGTERM):
        if signal.getsignal(sig) is not signal.SIG_IGN:    # left ignored by a parent: keep
            signal.signal(sig, _on_signal)


# the commands that run the simulator (on the host, or behind the emulator)
SIMULATING = {"position", "pulse", "sweep", "identify", "presliding", "track", "breakaway",
              "paper", "bench",
              "campaign", "commission", "emulate", "check"}


def _compile_notice() -> None:
    """Once after an install: say that the simulator compiles, and compile it all now (not
    in the middle of the command's work)."""
    from nanopos_cli.backends.sim_compile import COMPILE_S, KERNELS
    from nanopos_cli.physics import kernel_cache
    if kernel_cache.is_compiled(KERNELS):
        return
    sys.stderr.write(f"nanopos: compiling the simulator, once after an install: about "
                     f"{COMPILE_S} s\n")
    sys.stderr.flush()
    from nanopos_cli.backends.sim_compile import compile_all
    compile_all()


def _interruptible(fn, name: str):
    @functools.wraps(fn)
    def command(*args, **kwargs):
        try:
            if name in SIMULATING:
                _compile_notice()
            return fn(*args, **kwargs)
        except KeyboardInterrupt as exc:
            raise Interrupted(isinstance(exc, Terminated)) from None
    return command


for group in (experiments.app, campaign.app, commission.app, analysis.app, emulate.app,
              device.app):
    for command in group.registered_commands:
        command.callback = _interruptible(command.callback,
                                          command.name or command.callback.__name__)
        command.context_settings = {"help_option_names": ["--help"]}
        app.registered_commands.append(command)


def main() -> None:
    """Run the CLI: exit 0 on success, 2 for bad input (one line on stderr, nothing written),
    1 when the stage fails (one line; the stage was stopped), 130 on Ctrl-C and 143 on
    SIGTERM (the stage stopped, the run directory keeps what was measured, marked
    interrupted)."""
    from nanopos_cli.cli.render import error_line
    try:
        _take_signals()
        app(args=_root_options(sys.argv[1:]), prog_name="nanopos")
    except (Interrupted, KeyboardInterrupt) as exc:
        terminated = isinstance(exc, Terminated) or getattr(exc, "terminated", False)
        signal.signal(signal.SIGINT, signal.SIG_IGN)
        signal.signal(signal.SIGTERM, signal.SIG_IGN)
        sys.stderr.write(f"nanopos: {'terminated' if terminated else 'interrupted'}; the run "
                         f"directory keeps what was measured\n")
        sys.stdout.flush()
        sys.stderr.flush()
        # the run is recorded and the stage stopped: leave now, without the interpreter's
        # exit joining worker-pool threads that an interrupted pool can leave waiting
        os._exit(EXIT_TERMINATED if terminated else EXIT_INTERRUPTED)
    except NanoposError as exc:
        _traceback()
        error_line(str(exc))
        sys.exit(EXIT_RUNTIME if isinstance(exc, (BackendError, StorageError)) else EXIT_INPUT)
    except OSError as exc:              # a file that cannot be written (disk full, gone)
        _traceback()
        where = f"{exc.filename}: " if exc.filename else ""
        error_line(f"{where}{exc.strerror or exc}")
        sys.exit(EXIT_RUNTIME)
    except Exception as exc:            # a bug: one line, the traceback with --debug
        _traceback()
        error_line(f"internal error: {type(exc).__name__}: {exc} (nanopos --debug ... shows "
                   f"the traceback; please report it)")
        sys.exit(EXIT_RUNTIME)


def _traceback() -> None:
    if DEBUG["on"]:
        import traceback
        traceback.print_exc()
