"""The one Stage interface: what a stage controller executes on the device.

Subclass contract (scipy OdeSolver style): public methods validate arguments against the
stage's limits and record; the subclass implements the ``_impl`` methods and nothing else.
What a device must do for each operation (the rest criterion, the reasons an operation ends
with, the flags, the capture, the stage-time bound the host's timeouts follow, the confirmed
stop) is docs/protocol.md; the simulator (sim.py) and the serial stage (serial_stage.py)
implement it, and the emulator (emulator.py) puts the first behind the protocol for the second.
Every operation returns an ``OpResult`` whose samples are plain numpy arrays with unit-suffixed
names (SAMPLE_COLUMNS; a simulator adds position_true_m).  Times are the stage's own clock
(virtual in the simulator: it never sleeps).  ``truth()`` and ``true_position()`` are the
simulator channel: empty on a real stage.
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from dataclasses import dataclass, field

import numpy as np

from nanopos_cli.config.limits import Limits
from nanopos_cli.errors import BackendError, LimitError


@dataclass(frozen=True)
class Settle:
    """Rest detection on the device: the mean position over ``window_s`` moves at most tol_m,
    or give up after timeout_s."""
    window_s: float = 1.0
    tol_m: float = 5e-9
    timeout_s: float = 30.0


@dataclass(frozen=True)
class Brake:
    """The braking curve of a P move's approach (docs/protocol.md, ``pmove``): moving towards
    the target faster than sqrt(2 a (|e| - d)), the speed from which a deceleration
    ``decel_m_per_s2`` stops the stage ``standoff_m`` (d) before the target, the force follows
    that curve with gain ``gain_Ns_per_m`` instead of pushing on."""
    decel_m_per_s2: float
    gain_Ns_per_m: float
    standoff_m: float = 0.0


def braked(u: float, error_m: float, v: float, brake: Brake) -> float:
    """The P force ``u`` under the braking curve, s = sgn(e): moving towards the target faster
    than the curve's speed sqrt(2 a (|e| - d)), s min(s u, G (sqrt(2 a (|e| - d)) - s v));
    within the standoff (|e| <= d), -G v: braked to rest, no push on; else (slower than the
    curve, at rest or moving away) the P law itself, so the stage never stalls short of the
    curve for want of force."""
    s = 1.0 if error_m >= 0 else -1.0
    reach = abs(error_m) - brake.standoff_m
    if reach <= 0:
        return -brake.gain_Ns_per_m * v
    v_curve = math.sqrt(2.0 * brake.decel_m_per_s2 * reach)
    if s * v <= v_curve:
        return u
    return s * min(s * u, brake.gain_Ns_per_m * (v_curve - s * v))


REASONS = ("rested", "done", "timeout", "limit", "fault", "aborted")
# device flags, as in every reply of the serial protocol (docs/protocol.md)
FLAGS = {"WL": "travel limit reached", "FO": "overcurrent", "FS": "drive saturated",
         "FW": "watchdog: the host went silent", "FF": "device fault", "NI": "interrupted"}
SAMPLE_COLUMNS = ("time_s", "position_m", "force_N", "current_A", "voltage_V")


@dataclass
class OpResult:
    """How an operation ended.  ``reason``: rested (rest criterion met), done (a timed
    operation ran its duration), timeout (no rest within the timeout), limit (a soft limit
    stopped the drive), fault (the device stopped on a fault), aborted (stopped by the host or
    the watchdog).  ``flags``: the device's flags at the end (FLAGS).  ``samples``: the
    device's capture, columns SAMPLE_COLUMNS (a simulator adds position_true_m)."""
    samples: dict[str, np.ndarray]
    rested: bool = True
    start_position_m: float = float("nan")
    end_position_m: float = float("nan")
    info: dict = field(default_factory=dict)
    reason: str = ""
    flags: tuple[str, ...] = ()

    def __post_init__(self):
        if not self.reason:
            self.reason = "rested" if self.rested else "timeout"

    @property
    def displacement_m(self) -> float:
        return self.end_position_m - self.start_position_m


@dataclass(frozen=True)
class StopResult:
    """A confirmed stop: the drive is off (force_N is what the device applies now, 0), the
    stage is at rest (or not, within the device's stop timeout) at position_m."""
    force_N: float
    rested: bool
    position_m: float


class Stage(ABC):
    """A friction-limited positioning stage (simulated or real)."""

    limits: Limits
    resolution_m: float
    # the stage profile a simulated world was built from: the truth only a simulator can tell
    # (an estimator's check); None on a real stage, whose truth nobody knows
    world = None

    @property
    @abstractmethod
    def identity(self) -> dict: ...

    @abstractmethod
    def now(self) -> float:
        """The stage clock, s."""

    @property
    def is_simulated(self) -> bool:
        return False

    # ---- reads ------------------------------------------------------------------
    def read_position(self, n_avg: int = 1) -> float:
        """Measured position, the mean of n_avg consecutive sensor samples, m."""
        return self._read_position_impl(max(1, int(n_avg)))

    def read_current(self) -> float:
        return self._read_electrical_impl()[0]

    def read_voltage(self) -> float:
        return self._read_electrical_impl()[1]

    def true_position(self) -> float | None:
        """The simulator's true position; None on a real stage."""
        return None

    # ---- operations ------------------------------------------------------------
    def pulse(self, force_N: float, width_s: float, settle: Settle | None = Settle()) -> OpResult:
        """A force pulse of amplitude F and width t from rest, then wait for rest."""
        self.check_pulse(force_N, width_s)
        return self._pulse_impl(force_N, width_s, settle)

    def check_pulse(self, force_N: float, width_s: float) -> None:
        """``pulse``'s checks: LimitError where the pulse would not be applied."""
        self.limits.check_force(force_N, "pulse amplitude")
        self.limits.check_width(width_s)

    def p_move(self, target_m: float, gain_N_per_m: float, max_force_N: float,
               settle: Settle = Settle(window_s=0.5, tol_m=10e-9), timeout_s: float = 60.0,
               rate_Hz: float = 200.0, damping_Ns_per_m: float = 0.0,
               brake: Brake | None = None) -> OpResult:
        """P control towards target on the device until the stage rests (or timeout):
        F = clip(K (target - x) - D v, +-F_max), v the measured velocity (D = 0: the paper's
        P law); with ``brake``, limited by its braking curve (``braked``)."""
        self.check_p_move(target_m, gain_N_per_m, max_force_N, damping_Ns_per_m, brake)
        return self._p_move_impl(target_m, gain_N_per_m, max_force_N, settle, timeout_s, rate_Hz,
                                 damping_Ns_per_m, brake)

    def check_p_move(self, target_m: float, gain_N_per_m: float, max_force_N: float,
                     damping_Ns_per_m: float = 0.0, brake: Brake | None = None) -> None:
        """``p_move``'s checks: LimitError where the move would not be made."""
        self.limits.check_position(target_m)
        self.limits.check_force(max_force_N, "P-control force limit")
        if gain_N_per_m <= 0:
            raise LimitError("P gain must be positive")
        if damping_Ns_per_m < 0:
            raise LimitError("P damping must not be negative")
        if brake is not None and not (brake.decel_m_per_s2 > 0 and brake.gain_Ns_per_m > 0
                                      and brake.standoff_m >= 0):
            raise LimitError("a braking curve needs a positive deceleration and gain and a "
                             "standoff of at least 0")

    def hold_force(self, force_N: float, duration_s: float, record_dt_s: float = 0.05) -> OpResult:
        """Hold a constant force for a duration (force mode)."""
        self.check_hold(force_N, None)
        return self._hold_impl(force_N, None, duration_s, record_dt_s)

    def hold_voltage(self, voltage_V: float, duration_s: float,
                     record_dt_s: float = 0.05) -> OpResult:
        """Hold a constant motor voltage for a duration (voltage mode)."""
        self.check_hold(None, voltage_V)
        return self._hold_impl(None, voltage_V, duration_s, record_dt_s)

    def check_hold(self, force_N: float | None, voltage_V: float | None) -> None:
        """A hold's checks (a force or a voltage): LimitError where it would not be held."""
        if voltage_V is None:
            self.limits.check_force(force_N)
        else:
            self.limits.check_voltage(voltage_V)

    def ramp_force(self, rate_N_per_s: float, max_force_N: float,
                   motion_tol_m: float = 30e-9, record_dt_s: float = 0.01) -> OpResult:
        """Ramp the force from zero at ``rate`` (signed) until the stage moves by motion_tol
        (breakaway: info["breakaway_force_N"]) or |F| reaches max_force_N; then stop."""
        self.check_ramp(rate_N_per_s, max_force_N)
        return self._ramp_impl(rate_N_per_s, max_force_N, motion_tol_m, record_dt_s)

    def check_ramp(self, rate_N_per_s: float, max_force_N: float) -> None:
        """``ramp_force``'s checks: LimitError where the ramp would not be made."""
        self.limits.check_force(max_force_N, "ramp force limit")
        if rate_N_per_s == 0:
            raise LimitError("ramp rate must not be zero")

    def track(self, reference_m, rate_Hz: float, kp_per_s: float, kv_N_per_m_per_s: float,
              max_force_N: float) -> OpResult:
        """Follow a sampled reference with the device's cascaded P-P loop,
        F = kv (kp (ref - x) - v), at rate_Hz; samples are captured at that rate."""
        import numpy as np
        ref = np.asarray(reference_m, float)
        self.check_track(ref, max_force_N)
        return self._track_impl(ref, rate_Hz, kp_per_s, kv_N_per_m_per_s, max_force_N)

    def check_track(self, ref, max_force_N: float) -> None:
        """``track``'s checks: LimitError where the reference would not be followed."""
        import numpy as np
        if ref.size == 0 or not np.all(np.isfinite(ref)):
            raise LimitError("reference must be a non-empty finite series")
        self.limits.check_position(float(ref.min()), "reference minimum")
        self.limits.check_position(float(ref.max()), "reference maximum")
        self.limits.check_force(max_force_N, "tracking force limit")

    def track_excitation(self, excitation, rate_Hz: float, kp_per_s: float,
                         kv_N_per_m_per_s: float, max_force_N: float) -> OpResult:
        """Follow an excitation given by its parameters (start, span, speeds, acceleration,
        dwell, repeats, hold: config ExcitationSpec); a device generates the samples itself."""
        from nanopos_cli.physics.excitation import sampled
        ref = sampled(excitation, rate_Hz)
        return self.track(ref, rate_Hz, kp_per_s, kv_N_per_m_per_s, max_force_N)

    def _track_impl(self, ref, rate_Hz, kp, kv, max_force) -> OpResult:
        raise NotImplementedError(f"{type(self).__name__} cannot track a reference")

    def truth(self) -> dict:
        """Simulator internals for checking estimators (empty on a real stage)."""
        return {}

    def settle(self, settle: Settle = Settle()) -> OpResult:
        """No drive; wait until the stage rests."""
        return self._settle_impl(settle)

    def stop(self) -> "StopResult":
        """Remove the drive at once and confirm: the stage at rest, and where."""
        return self._stop_impl()

    # ---- subclass contract -------------------------------------------------------
    @abstractmethod
    def _read_position_impl(self, n_avg: int) -> float: ...

    @abstractmethod
    def _read_electrical_impl(self) -> tuple[float, float]: ...

    @abstractmethod
    def _pulse_impl(self, force_N, width_s, settle) -> OpResult: ...

    @abstractmethod
    def _p_move_impl(self, target_m, gain, max_force, settle, timeout_s, rate_Hz,
                     damping=0.0, brake=None) -> OpResult: ...

    @abstractmethod
    def _hold_impl(self, force_N, voltage_V, duration_s, record_dt_s) -> OpResult: ...

    @abstractmethod
    def _settle_impl(self, settle) -> OpResult: ...

    @abstractmethod
    def _ramp_impl(self, rate, max_force, motion_tol, record_dt_s) -> OpResult: ...

    @abstractmethod
    def _stop_impl(self) -> "StopResult": ...

    def close(self) -> None:
        """Stop the stage (confirmed) and release it; every exit path of a run calls this."""
        self.stop()

    def __enter__(self):
        return self

    def __exit__(self, etype, exc, tb):
        try:
            self.close()
        except BackendError:
            if etype is None:
                raise
            # already failing: that failure is the one to report (the stop could not be
            # confirmed either; the device's watchdog stops the drive)


class LoadRig(ABC):
    """A slide under static loads, read by the stage's sensor: what the pre-sliding test drives
    (the paper's Fig. 6: weights on the slide).  On the simulator a simulated slide; on a real
    rig the loads come from weights the operator places, or from a sub-breakaway drive force.

    Subclass contract: ``reset`` unloads completely and leaves the contact virgin (on a rig:
    remove the weights and re-seat the slide); ``load`` applies a load and holds it, returning
    the averaged readings during the hold, and raises LimitError("breakaway") when the slide
    slides; ``release`` drops a held load to zero and returns a fast record of the free
    oscillation (time_s, position_m); ``truth`` is what only a simulator knows (None on
    hardware)."""

    identity: dict
    slide_friction_N: float | None = None     # what the rig declares; None when unknown

    @abstractmethod
    def reset(self) -> None: ...

    @abstractmethod
    def load(self, force_N: float, hold_s: float, dt_s: float = 0.05
             ) -> tuple[np.ndarray, np.ndarray]: ...

    @abstractmethod
    def release(self, force_N: float, duration_s: float = 0.03
                ) -> tuple[np.ndarray, np.ndarray]: ...

    def truth(self) -> dict | None:
        return None

    def close(self) -> None:
        """Release the rig (a serial one closes its port)."""
