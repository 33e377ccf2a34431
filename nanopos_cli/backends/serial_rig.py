"""The pre-sliding load rig over the serial line (``rig ...`` commands of docs/protocol.md).

On an emulator the simulator channel creates the simulated slide for a seed; a real rig
declares its slide (``rig info``) and applies the loads its way (weights placed by the operator
at the device's prompt, or a sub-breakaway drive force)."""

from __future__ import annotations

import numpy as np

from nanopos_cli.backends.base import LoadRig
from nanopos_cli.backends.link import checked, open_link, read_capture
from nanopos_cli.backends.protocol import number, to_float
from nanopos_cli.errors import BackendError, LimitError

LOAD_TIMEOUT_FACTOR = 1.5


class SerialLoadRig(LoadRig):
    def __init__(self, url: str, seed: int = 0, port=None):
        self.url = url
        self.link = open_link(url, port)
        try:
            ident = checked(self.link.transact("id"), "id")
            self.simulated = ident.get("simulated") == "1"
            self.identity = {"backend": "serial", "url": url, "rig": "slide under loads",
                             **ident.values}
            if self.simulated:
                r = checked(self.link.transact("sim", "rig", seed), "sim rig")
            else:
                r = self.link.transact("rig", "info")
                if not r.ok and r.rejection == "BADCOMMAND":
                    raise BackendError(f"{url}: the device has no load rig (it answers `rig` "
                                       f"with BADCOMMAND): presliding needs one")
                checked(r, "rig info")
            self.slide_friction_N = to_float(r.get("slide_friction_N", "nan"))
        except BaseException:
            self.close()
            raise

    def reset(self) -> None:
        checked(self.link.transact("rig", "reset"), "rig reset")

    def _samples(self, rows: int):
        cap = read_capture(self.link, rows)
        if not cap:
            return np.zeros(0), np.zeros(0)
        return cap["time_s"], cap["position_m"]

    def load(self, force_N: float, hold_s: float, dt_s: float = 0.05):
        r = checked(self.link.transact("rig", "load", number(force_N), number(hold_s),
                                      number(dt_s), timeout_s=2.0 + hold_s *
                                      LOAD_TIMEOUT_FACTOR), "rig load")
        if r.get("reason") == "limit":
            raise LimitError("breakaway")
        return self._samples(int(r.number("rows")))

    def release(self, force_N: float, duration_s: float = 0.03):
        r = checked(self.link.transact("rig", "release", number(force_N), number(duration_s),
                                      timeout_s=10.0), "rig release")
        return self._samples(int(r.number("rows")))

    def truth(self) -> dict | None:
        if not self.simulated:
            return None
        r = checked(self.link.transact("sim", "rigtruth"), "sim rigtruth")
        return {k: to_float(v) for k, v in r.values.items()}

    def close(self) -> None:
        """A confirmed stop of the stage's drive, as every run ends, then the port let go."""
        try:
            checked(self.link.transact("stop", timeout_s=1.0, retries=3), "stop")
        finally:
            self.link.close()
