"""Every exception nanopos raises on purpose, in one tree.

    NanoposError                 base: the CLI prints str(exc) on one line and exits 2 for
                                 input errors, 1 for BackendError (a runtime failure)
    ├── UnitError                a quantity string that cannot be read ("10 furlongs")
    ├── SpecError                a spec or profile file that is malformed or invalid;
    │                            carries file, line and field
    ├── LimitError               a target beyond travel or a force beyond limits,
    │                            refused before anything moves
    ├── DataError                a measured file that cannot be used (columns, NaN, units)
    ├── BackendError             the stage cannot be reached or does not answer as it must
    │   ├── ProtocolError        a frame that does not parse (framing, checksum, fields)
    │   └── StageFault           the device stopped on a fault (its flags say which)
    ├── Cancelled                an operation cut by its owner (a Bluesky stop)
    └── StorageError             the run's files cannot be written mid-run (disk full, the
                                 folder gone): exit 1, the stage stopped, the journal kept

Foreign exceptions (yaml, pydantic, serial, OSError) are mapped at the boundary with
``raise ... from exc``.
"""

from __future__ import annotations


class NanoposError(Exception):
    """Base of all nanopos errors."""


class UnitError(NanoposError, ValueError):
    pass


class SpecError(NanoposError):
    def __init__(self, message: str, *, file: str | None = None, line: int | None = None,
                 field: str | None = None):
        self.file, self.line, self.field, self.detail = file, line, field, message
        where = ""
        if file:
            where = f"{file}"
            if line is not None:
                where += f":{line}"
            where += ": "
        if field:
            where += f"{field}: "
        super().__init__(where + message)


class LimitError(NanoposError):
    pass


class DataError(NanoposError):
    pass


class BackendError(NanoposError):
    """A runtime failure of the stage connection: exit code 1, not 2."""


class ProtocolError(BackendError):
    pass


class StageFault(BackendError):
    pass


class StorageError(NanoposError):
    """A run's record cannot be written once the run has begun: a runtime failure (exit 1)."""


class Cancelled(NanoposError):
    """An operation cut by its owner from another thread (a Bluesky device's stop)."""


class Terminated(KeyboardInterrupt):
    """SIGTERM, taken as an interrupt: the stage is stopped and the run kept, as on Ctrl-C."""
