"""The plant of physics/plant.py written plainly in Python: the tests' oracle for the compiled
step (physics/kernel.py).  The model is described in physics/plant.py."""


from __future__ import annotations

import cmath
import copy
import math

import numpy as np

from nanopos_cli.physics.interpolation import hermite
from nanopos_cli.physics.plant import SLIP, STICK, PlantParams
from nanopos_cli.physics.presliding import PreSliding
from nanopos_cli.physics.variability import Variability


def _propagate(x0: float, v0: float, A: float, K: float, c: float, M: float, t: float):
    """Exact solution of M x'' + c x' + K (x - x0) = A after time t from (x0, v0)."""
    if K <= 1e-9 * (c * c / M + 1.0):
        if c <= 0:
            return x0 + v0 * t + 0.5 * A / M * t * t, v0 + A / M * t
        tau = M / c
        v_inf = A / c
        e = math.exp(-t / tau)
        return x0 + v_inf * t + (v0 - v_inf) * tau * (1 - e), v_inf + (v0 - v_inf) * e
    y0 = -A / K                      # displacement from the equilibrium x0 + A/K
    disc = c * c - 4 * M * K
    if abs(disc) < 1e-12 * c * c:
        disc = -1e-12 * c * c        # critically damped: nudge to the oscillatory branch
    root = cmath.sqrt(disc)
    l1, l2 = (-c + root) / (2 * M), (-c - root) / (2 * M)
    a = (v0 - l2 * y0) / (l1 - l2)
    b = y0 - a
    e1, e2 = cmath.exp(l1 * t), cmath.exp(l2 * t)
    y = (a * e1 + b * e2).real
    v = (a * l1 * e1 + b * l2 * e2).real
    return x0 + A / K + y, v


class ReferencePlant:
    def __init__(self, params: PlantParams, seed: int = 0, x0_m: float = 0.0):
        self.p = params
        self.var = Variability(seed, params.macro_scatter, params.micro_scatter, params.travel_m)
        self.ps = PreSliding(params.presliding) if params.presliding else None
        self.t = 0.0
        self.x = x0_m          # drive position (equals the slide's without backlash)
        self.xs = x0_m         # slide position: what the interferometer sees
        self.v = 0.0
        self.mode = STICK
        self.direction = 0.0   # sign of motion while slipping
        self.last_direction = 0.0   # of the last slide (0: none yet)
        self.last_stop_t = 0.0
        self.breakaways = 0
        self.v_last_step_start = 0.0   # the velocity at the start of the last step
        self._stick_dt, self._slip_dt = params.stick_step_s, params.slip_step_s
        self._quiet_N = params.quiet_force_N
        if self.ps is not None:
            self.ps.set_position(0.0)
        self._x_ref = x0_m     # the pre-sliding bank is fed x - x_ref
        self._micro_key: tuple[float, float] | None = None
        self._micro_val = 1.0
        self._ff_key: tuple[float, float] | None = None
        self._ff_val = 1.0
        # no friction state can hold less than this: a smaller force never breaks away
        pp = params.effects.position_periodic
        fm, fd = params.effects.friction_map, params.effects.friction_drift
        self._static_min = params.friction.static_N * (1 - params.macro_scatter) * (
            1 - (pp.amplitude if pp else 0.0)) * (fm.min_factor if fm else 1.0) * (
            fd.min_factor if fd else 1.0)

    # ---- forces ------------------------------------------------------------------
    def friction_factor(self, x: float, t: float) -> float:
        key = (x, t)
        if key == self._ff_key:
            return self._ff_val
        f = self.var.macro(x, t)
        pp = self.p.effects.position_periodic
        if pp is not None:
            f *= pp.friction_factor(x)
        fm = self.p.effects.friction_map
        if fm is not None:
            f *= fm.friction_factor(x)
        fd = self.p.effects.friction_drift
        if fd is not None:
            f *= fd.friction_factor(t)
        self._ff_key, self._ff_val = key, f
        return f

    def external_force(self, x: float) -> float:
        e = self.p.effects
        f = 0.0
        if e.cogging is not None:
            f += e.cogging.force(x)
        if e.preload_spring is not None:
            f += e.preload_spring.force(x)
        if e.force_map is not None:
            f += e.force_map.force(x)
        return f

    def static_friction(self, direction: float = 0.0) -> float:
        """What holds the stage stuck against a drive in ``direction`` (0: either way)."""
        f = self.p.friction.static_N * self.friction_factor(self.x, self.t)
        if self.p.effects.stribeck_rise is not None:
            f += self.p.effects.stribeck_rise.extra_N
        ds = self.p.effects.dwell_stiction
        if ds is not None and self.mode == STICK:
            f += ds.extra(self.t - self.last_stop_t,
                          direction * self.last_direction < 0)
        return f

    def contact_force(self) -> float:
        """Q: the slide's pre-sliding reaction (elastic part; damping is added in the step)."""
        if self.ps is None or not self._in_contact():
            return 0.0
        return self._micro() * self.ps.elastic_force()

    def _micro(self) -> float:
        key = (self.xs, self.t)
        if key != self._micro_key:
            self._micro_key, self._micro_val = key, self.var.micro(self.xs, self.t)
        return self._micro_val

    def _in_contact(self) -> bool:
        bl = self.p.effects.backlash
        return bl is None or abs(self.x - self.xs) >= 0.5 * bl.gap_m * (1 - 1e-9)

    def _tangent(self, direction: float) -> float:
        ps = self.ps
        if ps is None or not self._in_contact():
            return 0.0
        return self._micro() * ps.tangent_for(direction)

    def is_quiet(self) -> bool:
        """Stuck, not moving, no force in the contact: nothing changes until the force does."""
        if self.mode != STICK:
            return False
        if self.ps is None:
            return True
        return abs(self.v) < 1e-10 and abs(self.contact_force()) < self._quiet_N

    # ---- integration ---------------------------------------------------------------
    def step(self, force_N: float, dt_max: float, extra_damping: float = 0.0) -> float:
        """Advance at most dt_max with applied force F (minus ``extra_damping`` v: a voltage
        drive's back-EMF, integrated exactly with the viscous friction); returns the time
        actually advanced (shorter when the stage stops or breaks away within the step)."""
        p = self.p
        self.v_last_step_start = self.v
        M, c = p.mass_kg, p.friction.viscous_Ns_per_m + extra_damping
        drive = force_N + self.external_force(self.x)
        if self.mode == STICK:
            if abs(drive) > self._static_min and abs(drive) > self.static_friction(drive):
                self.mode, self.direction = SLIP, math.copysign(1.0, drive)
                self.breakaways += 1
            elif self.is_quiet():
                self.v = 0.0
                self.t += dt_max
                return dt_max
        cs = p.presliding.damping_Ns_per_m if (self.ps is not None and self._in_contact()) else 0.0
        Q = self.contact_force()
        if self.mode == STICK:
            direction = -math.copysign(1.0, Q) if Q != 0 else (math.copysign(1.0, self.v)
                                                                if self.v else 1.0)
            K = self._tangent(direction)
            A = -Q
            dt = min(dt_max, self._stick_dt)
            x1, v1 = _propagate(self.x, self.v, A, K, c + cs, M, dt)
            self._commit(x1, v1, dt)
            return dt
        # SLIP
        s = self.direction
        A = self._slip_force(force_N, self.x, self.v, self.t) - Q
        K = self._tangent(s)
        dt = dt_max
        if not p.smooth:
            dt = min(dt, self._slip_dt)
            if abs(self.v) > 0:
                dt = min(dt, max(p.max_slip_travel_m / abs(self.v), 2e-4))
            # forces that change along the step are taken at its midpoint (predicted from the
            # start): held at the start, a position function lags half a step, which shows as
            # a ripple in quadrature, proportional to the speed
            a0 = (A - (c + cs) * self.v) / M
            A = self._slip_force(force_N, self.x + 0.5 * dt * self.v + 0.125 * a0 * dt * dt,
                                 self.v + 0.5 * a0 * dt, self.t + 0.5 * dt) - Q
        x1, v1 = _propagate(self.x, self.v, A, K, c + cs, M, dt)
        if v1 * s <= 0.0:
            # the stage stops inside this step: find the instant v = 0
            t0 = self._stop_time(A, K, c + cs, M, dt)
            x1, _ = _propagate(self.x, self.v, A, K, c + cs, M, t0)
            self._commit(x1, 0.0, t0)
            self.v = 0.0
            drive = force_N + self.external_force(self.x)
            if abs(drive) <= self.static_friction():
                self.last_direction = self.direction
                self.mode, self.direction = STICK, 0.0
                self.last_stop_t = self.t
            else:
                self.direction = math.copysign(1.0, drive)
            return t0
        self._commit(x1, v1, dt)
        return dt

    def _slip_force(self, force_N: float, x: float, v: float, t: float) -> float:
        """The drive, the external forces and the sliding friction against the direction of
        slip, at (x, v, t)."""
        e = self.p.effects
        level = self.p.friction.sliding_level(v) * self.friction_factor(x, t)
        if e.stribeck_rise is not None:
            level += e.stribeck_rise.level(v)
        return force_N + self.external_force(x) - self.direction * level

    def _stop_time(self, A, K, c, M, dt) -> float:
        if K <= 1e-9 * (c * c / M + 1.0) and c > 0:
            v_inf = A / c
            if v_inf * self.direction < 0:
                t0 = (M / c) * math.log((self.v - v_inf) / (-v_inf))
                return min(max(t0, 0.0), dt)
        lo, hi = 0.0, dt
        s = self.direction
        for _ in range(60):
            mid = 0.5 * (lo + hi)
            _, vm = _propagate(self.x, self.v, A, K, c, M, mid)
            if vm * s > 0:
                lo = mid
            else:
                hi = mid
        return hi

    def _commit(self, x1: float, v1: float, dt: float) -> None:
        self.x, self.v = x1, v1
        self.t += dt
        bl = self.p.effects.backlash
        if bl is None:
            self.xs = x1
        else:
            half = 0.5 * bl.gap_m
            if self.x - self.xs > half:
                self.xs = self.x - half
            elif self.xs - self.x > half:
                self.xs = self.x + half
        if self.ps is not None:
            self.ps.set_position(self.xs - self._x_ref)
            if self.ps.creep(dt):
                self.ps.set_position(self.xs - self._x_ref)

    def advance(self, force_N: float, duration_s: float) -> None:
        """Advance exactly ``duration_s`` at constant applied force."""
        self.advance_within(force_N, duration_s, -math.inf, math.inf)

    def advance_within(self, force_N: float, duration_s: float, lo_m: float,
                       hi_m: float) -> bool:
        """``advance``, stopping after the first step that leaves [lo_m, hi_m] (the slide's
        position); True if it left."""
        end = self.t + duration_s
        while end - self.t > 1e-12:
            self.step(force_N, end - self.t)
            if self.xs < lo_m or self.xs > hi_m:
                return True
        return False

    def capture(self, force_N: float, times: np.ndarray, true: np.ndarray, done: int,
                deadline_s: float, lo_m: float, hi_m: float) -> tuple[int, int]:
        """Steps at constant force up to the last of ``times`` (increasing), filling ``true``
        from ``done`` on with the slide's position at each time, read from its step's cubic
        Hermite.  Returns (captures done, status): 0 done, 1 the deadline came before a step,
        2 a step left [lo_m, hi_m] (its captures not filled)."""
        n = times.size
        while done < n:
            if self.t >= deadline_s:
                return done, 1
            t0, x0, v0 = self.t, self.xs, self.v
            self.step(force_N, times[-1] - self.t)
            t1, x1, v1 = self.t, self.xs, self.v
            if x1 < lo_m or x1 > hi_m:
                return done, 2
            j = int(np.searchsorted(times, t1 + 1e-12, side="right"))
            if j > done:
                true[done:j] = hermite((t0, t1), (x0, x1), (v0, v1), times[done:j])
                done = j
            if times[-1] - self.t <= 1e-12:
                break
        return done, 0

    def pulse_response(self, force_N: float, width_s: float, tau_s: np.ndarray,
                       rest_after_s: float) -> tuple[float, float, np.ndarray, float]:
        """A pulse of ``force_N`` for ``width_s``, then no drive: the coast to the macro stop
        (at most 100 widths + 10 s), the slide at ``tau_s`` after the stop (from 0, on a
        grid; captured as ``capture`` does where there is more than the stop itself) and at
        rest, ``rest_after_s`` after the stop.  Returns (the pulse's end, the stop, the
        positions at tau_s, the rest position); the rest model's question (control/rest.py).
        kernel_response.py compiles it."""
        self.advance(force_N, width_s)
        t_end = self.t
        limit = t_end + 100 * max(width_s, 1e-3) + 10.0
        while self.mode != STICK and self.t < limit:
            self.step(0.0, limit - self.t)       # the plant finds the stop inside a step
        t_stop = self.t
        xs = np.full(tau_s.size, self.xs)
        if tau_s.size > 1:
            self.capture(0.0, t_stop + tau_s, xs, 0, math.inf, -math.inf, math.inf)
        self.advance(0.0, rest_after_s - (self.t - t_stop))
        return t_end, t_stop, xs, self.xs

    def clone(self) -> "ReferencePlant":
        """An independent copy of this plant, its state included."""
        return copy.deepcopy(self)

    def micro_factor(self, x: float, t: float) -> float:
        """The pre-sliding scatter's multiplier at (x, t)."""
        return self.var.micro(x, t)
