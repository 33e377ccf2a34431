"""A nanopos stage as a Bluesky device (``pip install 'nanopos[bluesky]'``).

``NanoposStage(name)`` follows Bluesky's protocols: Movable (``set`` runs nanopos's closed-loop
positioning, P control then adaptive pulses, and returns an ophyd Status that finishes when the
procedure stops: done when within tolerance, failed with the reason otherwise), Readable
(``read``/``describe``: the position reading in metres, and on the simulator the true
position), Configurable (the stage, backend, tolerance; the last move's pulses, settle time and
stop reason), and Stoppable (``stop``: the move is cut at its next operation and the stage
stopped, confirmed).  It works on the simulator (default) and over serial (``backend=URL``)::

    from bluesky import RunEngine
    import bluesky.plans as bp
    from nanopos_cli.bluesky import NanoposStage

    stage = NanoposStage("stage")                 # the simulated paper stage
    RE = RunEngine()
    RE(bp.scan([stage], stage, 0, 40e-6, 5))      # 5 points from 0 to 40 um
"""

from __future__ import annotations

import threading
import time

from nanopos_cli.errors import Cancelled, NanoposError

OPERATIONS = ("pulse", "p_move", "hold_force", "hold_voltage", "settle", "ramp_force",
              "track", "track_excitation")


class _Guarded:
    """The stage as the positioning procedure sees it: before each operation, a stop asked
    for from another thread ends the move (a serial stage also cuts the operation running,
    with a confirmed stop, at its next status poll)."""

    def __init__(self, stage, stopping: threading.Event):
        self._stage, self._stopping = stage, stopping

    def __getattr__(self, name):
        attr = getattr(self._stage, name)
        if name not in OPERATIONS:
            return attr

        def operation(*args, **kwargs):
            if self._stopping.is_set():
                raise Cancelled("the move was stopped")
            return attr(*args, **kwargs)
        return operation


class NanoposStage:
    """A positioning stage for Bluesky plans; every argument but the name has a default.

    ``stage``: a shipped profile name or a YAML path; ``backend``: "sim" or a serial address;
    ``seed``: the simulated world's; ``start``: where a simulated world begins (m);
    ``tolerance``: the stop tolerance (a length in m, or "1 resolution"); ``controller``:
    adaptive (default), p or fixed-pulse.
    """

    def __init__(self, name: str, stage: str = "paper", backend: str = "sim", seed: int = 0,
                 start: float = 0.0, tolerance="1 resolution", controller: str = "adaptive",
                 parent=None):
        from nanopos_cli.backends.factory import open_stage
        from nanopos_cli.config.loading import load_profile
        self.name, self.parent = name, parent
        self.profile = load_profile(stage).model
        self.backend, self.tolerance, self.controller = backend, tolerance, controller
        self._stage = open_stage(self.profile, backend, seed, start_m=start)
        self._lock = threading.Lock()          # one operation on the stage at a time
        self._stopping = threading.Event()
        self._stage.cancel = self._stopping    # a serial stage cuts a running operation
        self._thread: threading.Thread | None = None
        self.last_move: dict = {}
        self.setpoint = start

    # ---- Movable ----------------------------------------------------------------------
    def set(self, value: float):
        """Position the stage at ``value`` (m); the Status finishes when the procedure
        stops."""
        from ophyd.status import Status
        status = Status(obj=self)
        target = float(value)
        with self._lock:
            self._stopping.clear()
            start = self._stage.read_position()
            from nanopos_cli.config.experiments import PositionSpec
            from nanopos_cli.procedures.position import plan_position
            # planned and checked against the limits before anything moves (a refusal
            # raises here, in the plan, as the command line refuses)
            spec = PositionSpec(stage=self.profile, target=target, start=start,
                                tolerance=self.tolerance, controller=self.controller, hold=0.0)
            plan = plan_position(spec, self.profile)
        self.setpoint = target

        def move():
            from nanopos_cli.procedures.position import run_position
            try:
                with self._lock:
                    out = run_position(plan, _Guarded(self._stage, self._stopping))
                self.last_move = out
                if out["stop_reason"] != "within_tolerance":
                    raise NanoposError(f"{self.name}: stopped {out['final_error_m']:.3g} m "
                                       f"from {target:.6g} m ({out['stop_reason']})")
            except Exception as exc:          # the Status carries every failure
                self._confirmed_stop()
                status.set_exception(exc)
                return
            status.set_finished()

        self._thread = threading.Thread(target=move, name=f"{self.name}-move", daemon=True)
        self._thread.start()
        return status

    @property
    def position(self) -> float:
        return self.setpoint

    # ---- Stoppable --------------------------------------------------------------------
    def stop(self, *, success: bool = False) -> None:
        """Cut the move at its next operation and stop the stage (confirmed)."""
        self._stopping.set()
        if self._thread is not None:
            self._thread.join(timeout=30)
        self._confirmed_stop()

    def _confirmed_stop(self) -> None:
        with self._lock:
            self._stage.stop()

    # ---- Readable ---------------------------------------------------------------------
    def read(self) -> dict:
        now = time.time()
        with self._lock:
            x = self._stage.read_position()
            true = self._stage.true_position()
        out = {self.name: {"value": float(x), "timestamp": now}}
        if true is not None:
            out[f"{self.name}_true"] = {"value": float(true), "timestamp": now}
        return out

    def describe(self) -> dict:
        source = f"nanopos:{self.profile.name}:{self.backend}"
        out = {self.name: {"source": source, "dtype": "number", "shape": [], "units": "m",
                           "precision": 10}}
        if self._stage.is_simulated:
            out[f"{self.name}_true"] = {"source": source + ":truth", "dtype": "number",
                                        "shape": [], "units": "m", "precision": 10}
        return out

    @property
    def hints(self) -> dict:
        return {"fields": [self.name]}

    # ---- Configurable -----------------------------------------------------------------
    def read_configuration(self) -> dict:
        now = time.time()
        m = self.last_move
        values = {"stage": self.profile.name, "backend": self.backend,
                  "controller": self.controller, "tolerance": str(self.tolerance),
                  "static_friction_N": float(self.profile.friction.static),
                  "last_pulses": int(m.get("pulses", 0)),
                  "last_settle_time_s": float(m.get("settle_time_s", 0.0)),
                  "last_stop_reason": str(m.get("stop_reason", "none"))}
        return {f"{self.name}_{k}": {"value": v, "timestamp": now} for k, v in values.items()}

    def describe_configuration(self) -> dict:
        units = {"static_friction_N": "N", "last_settle_time_s": "s"}
        out = {}
        for key, item in self.read_configuration().items():
            v = item["value"]
            dtype = "string" if isinstance(v, str) else ("integer" if isinstance(v, int)
                                                         else "number")
            short = key[len(self.name) + 1:]
            out[key] = {"source": f"nanopos:{short}", "dtype": dtype, "shape": [],
                        **({"units": units[short]} if short in units else {})}
        return out

    def close(self) -> None:
        """Stop the stage and let the port go."""
        self.stop()
        self._stage.close()
