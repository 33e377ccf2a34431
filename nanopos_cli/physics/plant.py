"""The integrated model of eq. (4): macro stick-slip of the drive plus pre-sliding of the slide.

Rigid coupling (docs/physics.md 3: with k large, X ~ x): one position x, velocity v, mass M, and
two friction states.

* slip:  M v' = F + F_ext(x) - sgn(v) F_a(v, x, t) - c v - Q
* stick: M v' = -Q - c v                                    (eq. 4, second row)
  The drive's static friction holds the applied force (|F + F_ext| <= F_s) but not the
  slide's pre-sliding reaction Q, so the slide's elastic deformation springs back after a
  pulse and only slipped elements and the plastic part remain.  The paper writes this row
  without the viscous term; we keep c v there, otherwise the spring-back would oscillate
  undamped for ever (an interpretation, stated in the README).
* breakaway when |F + F_ext| > F_s; a sliding stage sticks when v reaches zero with
  |F + F_ext| <= F_s (exact event, no chattering, no drift while stuck).

Q = m_micro(x, t) sigma(x) + c_s v is the slide's pre-sliding force (presliding.py);
F_a = m_macro(x, t) [F_c + Stribeck](1 + periodic) + undeclared Stribeck rise.

Each step freezes the non-linear forces at the step start and integrates the remaining
linear system  M x'' + c x' + K (x - x0) = A  exactly (K = tangent stiffness of the contact),
so a pure macro pulse is integrated in closed form and agrees with eq. (3) to rounding.
The plant knows nothing of clocks or sensors: ``step(F, dt)`` advances model time it owns.
The step is compiled (physics/kernel.py); ``Plant`` holds its state.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass, field

import numpy as np

from nanopos_cli.physics import kernel as _k
from nanopos_cli.physics.effects import Effects
from nanopos_cli.physics.friction import MacroFriction
from nanopos_cli.physics.interpolation import second_derivatives
from nanopos_cli.physics.kernel_response import capture as _capture
from nanopos_cli.physics.kernel_response import pulse_response as _pulse_response
from nanopos_cli.physics.presliding import PreslidingParams, element_bank
from nanopos_cli.physics.variability import Variability

STICK, SLIP = "stick", "slip"


@dataclass(frozen=True)
class PlantParams:
    mass_kg: float
    friction: MacroFriction
    presliding: PreslidingParams | None = None
    effects: Effects = field(default_factory=Effects)
    macro_scatter: float = 0.0
    micro_scatter: float = 0.0
    max_slip_step_s: float = 5e-3       # slip steps with position-dependent forces
    max_stick_step_s: float = 0.2       # spring-back steps (omega dt ~ 0.35, exact linear part)
    max_slip_travel_m: float = 2e-6     # and at most this far per slip step
    travel_m: float = 10e-3             # length over which the friction scatter is defined

    @property
    def contact_omega(self) -> float:
        """The contact's highest natural frequency, sqrt((k1 + k2) / M), rad/s (0 without)."""
        ps = self.presliding
        return math.sqrt((ps.k1_N_per_m + ps.k2_N_per_m) / self.mass_kg) if ps else 0.0

    @property
    def stick_step_s(self) -> float:
        """Spring-back steps: at most max_stick_step_s and omega dt <= 0.35 (the paper stage's
        omega 1.8 rad/s gives the 0.2 s; a light slide's contact rings at 100 Hz)."""
        w = self.contact_omega
        return min(self.max_stick_step_s, 0.35 / w) if w > 0 else self.max_stick_step_s

    @property
    def slip_step_s(self) -> float:
        w = self.contact_omega
        return min(self.max_slip_step_s, 0.35 / w) if w > 0 else self.max_slip_step_s

    @property
    def quiet_force_N(self) -> float:
        """A contact force below this is at rest: 1e-4 N, or 0.05 nm of deformation in a
        stiffer-per-force contact (1e-4 N is 0.05 nm on the paper stage's 2.3 N/um)."""
        ps = self.presliding
        return min(1e-4, (ps.k1_N_per_m + ps.k2_N_per_m) * 5e-11) if ps else 1e-4

    @property
    def smooth(self) -> bool:
        """No position- or time-dependent forces: slip segments can be integrated in one go."""
        e = self.effects
        return (self.presliding is None and self.macro_scatter == 0 and e.position_periodic is None
                and e.friction_map is None and e.friction_drift is None
                and e.cogging is None and e.preload_spring is None and e.stribeck_rise is None
                and e.force_map is None and e.viscous_map is None and e.viscous_drift is None
                and self.friction.stribeck_velocity_m_per_s is None)


@functools.lru_cache(maxsize=256)
def _terms(seed: int, travel_m: float):
    """The friction scatter's functions for a seed (the amplitudes scale them in the kernel)."""
    return Variability(seed, 1.0, 1.0, travel_m).term_table()


def _parameters(params: PlantParams, k_sum: float) -> tuple[np.ndarray, np.ndarray]:
    """The kernel's parameters (kernel.PARAMS, an array of one record) and knot table KN
    (three rows per map)."""
    f, ps, e = params.friction, params.presliding, params.effects
    Pa = np.zeros(1, _k.PARAMS)     # one record: numba takes Pa[0] as a record
    P = Pa[0]
    P["mass"], P["viscous"] = params.mass_kg, f.viscous_Ns_per_m
    P["static"], P["coulomb"] = f.static_N, f.coulomb_N
    P["vs"], P["vs_exp"] = f.stribeck_velocity_m_per_s or 0.0, f.stribeck_exponent
    if ps is not None:
        P["has_ps"], P["damping_ps"] = 1.0, ps.damping_Ns_per_m
        P["lam"], P["n"], P["alpha"] = ps.lambda_m, ps.n, ps.alpha_per_s
    P["macro_a"], P["micro_a"] = params.macro_scatter, params.micro_scatter
    P["slip_travel"] = params.max_slip_travel_m
    P["stick_dt"], P["slip_dt"] = params.stick_step_s, params.slip_step_s
    P["quiet"], P["smooth"] = params.quiet_force_N, float(params.smooth)
    pp, fm, fd = e.position_periodic, e.friction_map, e.friction_drift
    # no friction state can hold less than this: a smaller force never breaks away
    P["static_min"] = f.static_N * (1 - params.macro_scatter) * (
        1 - (pp.amplitude if pp else 0.0)) * (fm.min_factor if fm else 1.0) * (
        fd.min_factor if fd else 1.0)
    P["ksum"] = k_sum
    if pp is not None:
        P["pp"], P["pp_a"] = 1.0, pp.amplitude
        P["pp_period"], P["pp_phase"] = pp.period_m, pp.phase_rad
    if e.cogging is not None:
        c = e.cogging
        P["cog"], P["cog_a"] = 1.0, c.amplitude_N
        P["cog_period"], P["cog_phase"] = c.period_m, c.phase_rad
    if e.preload_spring is not None:
        sp = e.preload_spring
        P["spring"], P["spring_k"], P["spring_x0"] = 1.0, sp.stiffness_N_per_m, sp.rest_position_m
    if e.stribeck_rise is not None:
        sr = e.stribeck_rise
        P["rise"], P["rise_extra"], P["rise_v"] = 1.0, sr.extra_N, sr.velocity_m_per_s
    if e.dwell_stiction is not None:
        ds = e.dwell_stiction
        P["dwell"], P["dwell_extra"], P["dwell_tau"] = 1.0, ds.extra_N, ds.time_constant_s
        P["dwell_log"], P["dwell_rev"] = float(ds.law == "log"), ds.reversal_N
    if e.backlash is not None:
        P["backlash"], P["gap"] = 1.0, e.backlash.gap_m
    vm, vd = e.viscous_map, e.viscous_drift
    tables = [(fm.knots, fm.factors) if fm else None, (fd.knots, fd.factors) if fd else None,
              (e.force_map.positions_m, e.force_map.forces_N) if e.force_map else None,
              (vm.knots, vm.factors) if vm else None, (vd.knots, vd.factors) if vd else None]
    width = max([len(t[0]) for t in tables if t] + [1])
    KN = np.zeros((15, width))      # per map: knots, values, the spline's second derivatives
    for i, (flag, count) in enumerate((("fmap", "fmap_n"), ("fdrift", "fdrift_n"),
                                        ("force", "force_n"), ("vmap", "vmap_n"),
                                        ("vdrift", "vdrift_n"))):
        if tables[i] is not None:
            xs, ys = tables[i]
            P[flag], P[count] = 1.0, len(xs)
            KN[3 * i, :len(xs)], KN[3 * i + 1, :len(ys)] = xs, ys
            KN[3 * i + 2, :len(xs)] = second_derivatives(xs, ys)
    return Pa, KN


_MODE = _k.STATE.names.index("mode")


def _state(name: str, kind=float) -> property:
    """A read-only attribute that is field ``name`` of the kernel's state record (read through
    a float view of the record: a record's own field access costs a microsecond in Python)."""
    i = _k.STATE.names.index(name)
    return property(lambda self: kind(self._f[i]))


class Plant:
    """The plant's state (kernel.STATE) and the compiled step's constant tables, with the
    operations the simulator and the rest model use (step, advance, capture, pulse_response,
    clone, friction_factor, micro_factor)."""

    def __init__(self, params: PlantParams, seed: int = 0, x0_m: float = 0.0):
        self.p = params
        self._W, self._FR, self._PH = _terms(seed, params.travel_m)
        ps = params.presliding
        if ps is not None:
            self._kk, self._d = element_bank(ps)
        else:
            self._kk, self._d = np.zeros(1), np.ones(1)
        self._d_in = self._d * (1 - 1e-9)
        self._z = np.zeros_like(self._kk)
        self._Pa, self._KN = _parameters(params, float(self._kk.sum()))
        self._P = self._Pa[0]
        self._store = np.zeros(1, _k.STATE)
        self._f = self._store.view(np.float64)     # every field is a float64
        self._S = self._store[0]                   # a view: what the kernels change
        for name in ("x", "xs", "xref"):
            self._S[name] = x0_m

    # ---- state: the kernel's state record, read as attributes ---------------------------
    def _set_t(self, value: float) -> None:   # a jammed axis (the emulator): time passes alone
        self._S["t"] = value

    t = property(_state("t").fget, _set_t)
    x, xs, v = _state("x"), _state("xs"), _state("v")
    v_last_step_start = _state("v_last")
    breakaways = _state("breakaways", int)
    last_direction, last_stop_t = _state("last_dir"), _state("last_stop")
    direction = _state("dir")

    @property
    def mode(self) -> str:
        return SLIP if self._f[_MODE] else STICK

    def start_sliding(self, velocity_m_per_s: float) -> None:
        """Put the stage in slip at this speed (a test's or a scenario's initial state)."""
        S = self._S
        S["v"], S["mode"], S["dir"] = velocity_m_per_s, 1.0, 1.0 if velocity_m_per_s >= 0 else -1.0

    # ---- what the simulator asks ---------------------------------------------------
    def friction_factor(self, x: float, t: float) -> float:
        return _k.friction_factor(self._S, self._P, self._W, self._FR, self._PH, self._KN,
                                  float(x), float(t))

    def micro_factor(self, x: float, t: float) -> float:
        return _k.micro_factor(self._S, self._P, self._W, self._FR, self._PH, self._KN,
                               float(x), float(t))

    def static_friction(self, direction: float = 0.0) -> float:
        return _k.static_friction(*self.kernel_state(), float(direction))

    def external_force(self, x: float) -> float:
        return _k.external_force(self._P, self._KN, float(x))

    def contact_force(self) -> float:
        return _k.contact_force(*self.kernel_state())

    def step(self, force_N: float, dt_max: float, extra_damping: float = 0.0) -> float:
        """Advance at most dt_max with applied force F (minus ``extra_damping`` v: a voltage
        drive's back-EMF, integrated exactly with the viscous friction); returns the time
        actually advanced (shorter when the stage stops or breaks away within the step)."""
        return _k.step(*self.kernel_state(), float(force_N), float(dt_max),
                       float(extra_damping))

    def advance(self, force_N: float, duration_s: float) -> None:
        """Advance exactly ``duration_s`` at constant applied force."""
        _k.advance(*self.kernel_state(), float(force_N), float(duration_s))

    def advance_within(self, force_N: float, duration_s: float, lo_m: float,
                       hi_m: float) -> bool:
        """``advance``, stopping after the first step that leaves [lo_m, hi_m] (the slide's
        position); True if it left."""
        return _k.advance_within(*self.kernel_state(), float(force_N), float(duration_s),
                                 float(lo_m), float(hi_m))

    def capture(self, force_N: float, times: np.ndarray, true: np.ndarray, done: int,
                deadline_s: float, lo_m: float, hi_m: float) -> tuple[int, int]:
        """Steps at constant force until times[-1], filling ``true`` from ``done`` on with the
        slide's position at each time, read from its step's cubic Hermite.  Returns (captures
        done, status): 0 done, 1 the deadline came before a step, 2 a step left [lo_m, hi_m]
        (its captures not filled)."""
        return _capture(*self.kernel_state(), float(force_N), times, true, int(done),
                          float(deadline_s), float(lo_m), float(hi_m))

    def pulse_response(self, force_N: float, width_s: float, tau_s: np.ndarray,
                       rest_after_s: float) -> tuple[float, float, np.ndarray, float]:
        """A pulse of ``force_N`` for ``width_s``, then no drive: the coast to the macro stop
        (at most 100 widths + 10 s), the slide at ``tau_s`` after the stop (from 0, on a
        grid) and at rest, ``rest_after_s`` after the stop.  Returns (the pulse's end, the
        stop, the positions at tau_s, the rest position); the rest model's question
        (control/rest.py)."""
        times, xs = np.empty(tau_s.size), np.empty(tau_s.size)
        t_end, t_stop, x_rest = _pulse_response(*self.kernel_state(), float(force_N),
                                                float(width_s), tau_s, times, xs,
                                                float(rest_after_s))
        return t_end, t_stop, xs, x_rest

    def clone(self) -> "Plant":
        """An independent copy: the state (its record, z) copied, the constant tables
        shared."""
        twin = object.__new__(Plant)
        twin.__dict__.update(self.__dict__)
        twin._store, twin._z = self._store.copy(), self._z.copy()
        twin._bind()
        return twin

    def _bind(self) -> None:
        """The views of the state record and the parameters, onto this plant's own arrays
        (the kernels change the record through ``_S``)."""
        self._S, self._f = self._store[0], self._store.view(np.float64)
        self._P = self._Pa[0]

    def __deepcopy__(self, memo) -> "Plant":
        """A deep copy whose record view is its own copy's (copied alone, the view would
        be a detached record: the kernels would advance a state nothing reads)."""
        import copy
        twin = object.__new__(Plant)
        memo[id(self)] = twin
        for k, v in self.__dict__.items():
            if k not in ("_S", "_f", "_P"):
                setattr(twin, k, copy.deepcopy(v, memo))
        twin._bind()
        return twin

    def kernel_arrays(self) -> tuple:
        """``kernel_state`` with the state and the parameters as arrays of one record: the
        simulator's hot loops take them so (numba takes an array from Python in 0.4 us, a
        record in 2.5)."""
        return (self._store, self._z, self._Pa, self._kk, self._d, self._d_in, self._W,
                self._FR, self._PH, self._KN)

    def kernel_state(self) -> tuple:
        """The compiled functions' first arguments (S, z, P, k, d, d_in, W, FR, PH, KN): for
        the simulator's compiled loops (backends/sim_loops.py), which advance this plant."""
        return (self._S, self._z, self._P, self._kk, self._d, self._d_in, self._W, self._FR,
                self._PH, self._KN)
