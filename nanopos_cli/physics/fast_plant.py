"""The plant behind the simulator: the compiled step (kernel.py) where it applies, else the
reference ``Plant``.

``new_plant(params, seed, x0_m)`` is what the simulator and the rest model construct.  The
compiled plant covers every profile but one with backlash (the drive and the slide then move
apart; the reference plant has that).  Without numba (or with NANOPOS_REFERENCE_PLANT=1) every
profile gets the reference plant: the same results, about 30 times slower per step.
"""

from __future__ import annotations

import functools
import os

import numpy as np

from nanopos_cli.physics.interpolation import second_derivatives
from nanopos_cli.physics.plant import SLIP, STICK, Plant, PlantParams
from nanopos_cli.physics.presliding import element_bank
from nanopos_cli.physics.variability import Variability

try:                                    # a compiled kernel where numba is installed
    from nanopos_cli.physics import kernel as _k
    from nanopos_cli.physics.kernel_response import pulse_response as _pulse_response
except ImportError:                     # pragma: no cover - numba is a dependency
    _k = None


def compiled(params: PlantParams) -> bool:
    """True when ``new_plant`` gives the compiled plant for these parameters."""
    if _k is None or os.environ.get("NANOPOS_REFERENCE_PLANT") == "1":
        return False
    return params.effects.backlash is None      # the kernel has every effect but backlash


@functools.lru_cache(maxsize=256)
def _terms(seed: int, travel_m: float):
    """The friction scatter's functions for a seed (the amplitudes scale them in the kernel)."""
    return Variability(seed, 1.0, 1.0, travel_m).term_table()


def _parameters(params: PlantParams, k_sum: float) -> tuple[np.ndarray, np.ndarray]:
    """The kernel's parameter vector P (P_* indices) and knot table KN (KN_* rows)."""
    f, ps, e = params.friction, params.presliding, params.effects
    P = np.zeros(_k.P_SIZE)
    P[_k.P_M], P[_k.P_C] = params.mass_kg, f.viscous_Ns_per_m
    P[_k.P_STATIC], P[_k.P_COULOMB] = f.static_N, f.coulomb_N
    P[_k.P_VS] = f.stribeck_velocity_m_per_s or 0.0
    P[_k.P_VS_EXP] = f.stribeck_exponent
    if ps is not None:
        P[_k.P_HAS_PS], P[_k.P_CS] = 1.0, ps.damping_Ns_per_m
        P[_k.P_LAMBDA], P[_k.P_N], P[_k.P_ALPHA] = ps.lambda_m, ps.n, ps.alpha_per_s
    P[_k.P_MACRO_A], P[_k.P_MICRO_A] = params.macro_scatter, params.micro_scatter
    P[_k.P_SLIP_TRAVEL] = params.max_slip_travel_m
    P[_k.P_STICK_DT], P[_k.P_SLIP_DT] = params.stick_step_s, params.slip_step_s
    P[_k.P_QUIET], P[_k.P_SMOOTH] = params.quiet_force_N, float(params.smooth)
    pp, fm, fd = e.position_periodic, e.friction_map, e.friction_drift
    P[_k.P_STATIC_MIN] = f.static_N * (1 - params.macro_scatter) * (
        1 - (pp.amplitude if pp else 0.0)) * (fm.min_factor if fm else 1.0) * (
        fd.min_factor if fd else 1.0)
    P[_k.P_KSUM] = k_sum
    if pp is not None:
        P[[_k.P_PP, _k.P_PP_A, _k.P_PP_PERIOD, _k.P_PP_PHASE]] = (
            1.0, pp.amplitude, pp.period_m, pp.phase_rad)
    if e.cogging is not None:
        c = e.cogging
        P[[_k.P_COG, _k.P_COG_A, _k.P_COG_PERIOD, _k.P_COG_PHASE]] = (
            1.0, c.amplitude_N, c.period_m, c.phase_rad)
    if e.preload_spring is not None:
        sp = e.preload_spring
        P[[_k.P_SPRING, _k.P_SPRING_K, _k.P_SPRING_X0]] = (
            1.0, sp.stiffness_N_per_m, sp.rest_position_m)
    if e.stribeck_rise is not None:
        sr = e.stribeck_rise
        P[[_k.P_RISE, _k.P_RISE_EXTRA, _k.P_RISE_V]] = (1.0, sr.extra_N, sr.velocity_m_per_s)
    if e.dwell_stiction is not None:
        ds = e.dwell_stiction
        P[[_k.P_DWELL, _k.P_DWELL_EXTRA, _k.P_DWELL_TAU, _k.P_DWELL_LOG, _k.P_DWELL_REV]] = (
            1.0, ds.extra_N, ds.time_constant_s, float(ds.law == "log"), ds.reversal_N)
    tables = [(fm.knots, fm.factors) if fm else None, (fd.knots, fd.factors) if fd else None,
              (e.force_map.positions_m, e.force_map.forces_N) if e.force_map else None]
    width = max([len(t[0]) for t in tables if t] + [1])
    KN = np.zeros((9, width))       # per map: knots, values, the spline's second derivatives
    for i, (flag, count) in enumerate(((_k.P_FMAP, _k.P_FMAP_N), (_k.P_FDRIFT, _k.P_FDRIFT_N),
                                        (_k.P_FORCE, _k.P_FORCE_N))):
        if tables[i] is not None:
            xs, ys = tables[i]
            P[flag], P[count] = 1.0, len(xs)
            KN[3 * i, :len(xs)], KN[3 * i + 1, :len(ys)] = xs, ys
            KN[3 * i + 2, :len(xs)] = second_derivatives(xs, ys)
    return P, KN


def new_plant(params: PlantParams, seed: int = 0, x0_m: float = 0.0):
    return CompiledPlant(params, seed, x0_m) if compiled(params) else Plant(params, seed, x0_m)


def _state(index: int, kind=float) -> property:
    """A read-only attribute that is entry ``index`` of the kernel's state vector."""
    return property(lambda self: kind(self._S[index]))


class CompiledPlant:
    """The reference Plant's interface as the simulator and the rest model use it (t, x, xs,
    v, mode, step, advance, capture, pulse_response, clone, friction_factor, micro_factor)
    over the compiled state."""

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
        self._P, self._KN = _parameters(params, float(self._kk.sum()))
        S = np.zeros(_k.S_SIZE)
        S[_k.S_X] = S[_k.S_XS] = S[_k.S_XREF] = x0_m
        self._S = S

    # ---- state: the kernel's state vector, read as the Python plant's attributes -------
    def _set_t(self, value: float) -> None:   # a jammed axis (the emulator): time passes alone
        self._S[_k.S_T] = value

    t = property(_state(_k.S_T).fget, _set_t)
    x, xs, v = _state(_k.S_X), _state(_k.S_XS), _state(_k.S_V)
    v_last_step_start = _state(_k.S_V_LAST)
    breakaways = _state(_k.S_BREAKAWAYS, int)
    last_direction, last_stop_t = _state(_k.S_LAST_DIR), _state(_k.S_LAST_STOP)
    direction = _state(_k.S_DIR)

    @property
    def mode(self) -> str:
        return SLIP if self._S[_k.S_MODE] else STICK

    # ---- what the simulator asks ---------------------------------------------------
    def friction_factor(self, x: float, t: float) -> float:
        return _k.friction_factor(self._S, self._P, self._W, self._FR, self._PH, self._KN,
                                  float(x), float(t))

    def micro_factor(self, x: float, t: float) -> float:
        return _k.micro_factor(self._S, self._P, self._W, self._FR, self._PH, self._KN,
                               float(x), float(t))

    def static_friction(self, direction: float = 0.0) -> float:
        return _k.static_friction(*self.kernel_state(), float(direction))

    def contact_force(self) -> float:
        if self.p.presliding is None:
            return 0.0
        return self.micro_factor(self.xs, self.t) * float(self._kk @ self._z)

    def step(self, force_N: float, dt_max: float, extra_damping: float = 0.0) -> float:
        return _k.step(*self.kernel_state(), float(force_N), float(dt_max),
                       float(extra_damping))

    def advance(self, force_N: float, duration_s: float) -> None:
        _k.advance(*self.kernel_state(), float(force_N), float(duration_s))

    def advance_within(self, force_N: float, duration_s: float, lo_m: float,
                       hi_m: float) -> bool:
        return _k.advance_within(*self.kernel_state(), float(force_N), float(duration_s),
                                 float(lo_m), float(hi_m))

    def capture(self, force_N: float, times: np.ndarray, true: np.ndarray, done: int,
                deadline_s: float, lo_m: float, hi_m: float) -> tuple[int, int]:
        return _k.capture(*self.kernel_state(), float(force_N), times, true, int(done),
                          float(deadline_s), float(lo_m), float(hi_m))

    def pulse_response(self, force_N: float, width_s: float, tau_s: np.ndarray,
                       rest_after_s: float) -> tuple[float, float, np.ndarray, float]:
        times, xs = np.empty(tau_s.size), np.empty(tau_s.size)
        t_end, t_stop, x_rest = _pulse_response(*self.kernel_state(), float(force_N),
                                                float(width_s), tau_s, times, xs,
                                                float(rest_after_s))
        return t_end, t_stop, xs, x_rest

    def clone(self) -> "CompiledPlant":
        """An independent copy: the state (S, z) copied, the constant tables shared."""
        twin = object.__new__(CompiledPlant)
        twin.__dict__.update(self.__dict__)
        twin._S, twin._z = self._S.copy(), self._z.copy()
        return twin

    def kernel_state(self) -> tuple:
        """The arrays the compiled functions take first (S, z, P, k, d, d_in, W, FR, PH, KN):
        for loops compiled elsewhere (backends/p_loop_kernel.py) that advance this plant."""
        return (self._S, self._z, self._P, self._kk, self._d, self._d_in, self._W, self._FR,
                self._PH, self._KN)
