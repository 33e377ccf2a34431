"""What the emulator can be made to do wrong, for tests: faults of the line and the device
(``Faults``), and readings of docs/protocol.md a device built from an ambiguous page could
make (``MISREADINGS``, for `nanopos check-device`)."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

# Readings of docs/protocol.md a device built from an ambiguous page could make; each makes
# the emulator wrong in one way, so that `nanopos check-device` is seen to catch it.
MISREADINGS = {
    "time-base": "capture times in seconds from the operation's start, not the `now` clock",
    "hold-off": "the drive switched off when a hold ends",
    "track-reference": "the track reference without its first dwell",
    "session-cache": "a new session answered from the previous session's replies",
    "limits": "the host's soft limits accepted but not enforced",
    "rest-window": "a pulse's or settle's rest window counted in blocks, one block short",
    "rest-tolerance": "a rest tolerance taken as +-tol (a range of up to 2 tol)",
    "idle-motion": "the stage moved after an operation that rested, before the next request",
}


@dataclass
class Faults:
    """Faults the emulator injects, for tests (all off by default; random ones seeded)."""
    drop: float = 0.0             # probability that a reply is not sent
    corrupt: float = 0.0          # probability that a reply has one character changed
    delay_s: float = 0.0          # every reply sent this late (wall time)
    fault_after: int = 0          # the Nth motion operation ends half-way on a device fault
    stuck: bool = False           # the axis does not move whatever the drive
    disconnect_after: int = 0     # stop answering after N requests (an unplugged cable)
    seed: int = 0
    rng: np.random.Generator = field(init=False, repr=False)

    def __post_init__(self):
        self.rng = np.random.default_rng([self.seed, 0xFA17])
