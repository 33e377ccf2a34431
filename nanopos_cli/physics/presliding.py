"""Pre-sliding of the ball slide: a RECONSTRUCTION of the Hsieh-Pan model's reported features.

The Hsieh-Pan equations (Wear 242, 2000) could not be found in public material (docs/physics.md 3).
What the paper reports they reproduce, and what this model is built and tested to reproduce:

1. non-linear loading curve;
2. almost linear unloading whose slope does not depend on where unloading starts;
3. a residual (plastic) displacement after unloading;
4. creep under a constant load;
5. damping c_s.

Construction (Generalized Maxwell-slip family plus a plastic element in series):

* Elastic part: N elasto-slide elements in parallel.  Element j is a spring k_j that slips
  (saturates) once its deformation reaches d_j.  Their virgin loading curve is designed to be
  the paper's non-linear spring  sigma(x) = k1 x + (k2 / beta) (1 - exp(-beta x)),  with the
  stiffness k1 + k2 at a reversal point and k1 at the end of the hysteresis loop, as the paper
  describes k1 and k2; beta sets how fast the k2 part saturates.  The k1 part saturates at the
  slide's gross-sliding friction ``slide_friction_N`` (an assumption: the paper gives none).
  Unloading re-sticks every element, so it starts at the full stiffness k1 + k2 whatever the
  turning point (Masing rule): almost linear, same slope.  Elements that slipped leave a residual
  displacement when the load is removed.
* Plastic part in series: x_p grows towards lambda |sigma|^n sgn(sigma) at rate alpha (work
  hardening, irreversible within a load excursion); this is the creep under a constant load.
* Damping: c_s v on the slide.

Units assumed (docs/physics.md 1): k1, k2 in N/um (printed "N/m"), beta in 1/um, lambda in um/N^n,
alpha in 1/s, c_s in N s/mm (printed "kg/s").  Profiles give them with units; this module is SI.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass, field

import numpy as np


@dataclass(frozen=True)
class PreslidingParams:
    k1_N_per_m: float = 0.13e6
    k2_N_per_m: float = 2.13e6
    beta_per_m: float = 5.0e6
    n: float = 2.81
    lambda_m: float = 0.09e-6          # lambda in m / N^n
    alpha_per_s: float = 1.0
    damping_Ns_per_m: float = 900.0    # c_s = 0.9 N s/mm
    slide_friction_N: float = 1.0     # the library default; the paper profile uses 0.1 N
    slide_mass_kg: float = 1.0
    elements: int = 24


def element_bank(p: PreslidingParams) -> tuple[np.ndarray, np.ndarray]:
    """Stiffness k_j (N/m) and slip displacement d_j (m) of the Maxwell-slip elements (see
    ``_bank``; computed once per parameter set, a fresh copy each call)."""
    k, d = _bank(p)
    return k.copy(), d.copy()


@functools.lru_cache(maxsize=64)
def _bank(p: PreslidingParams) -> tuple[np.ndarray, np.ndarray]:
    """Stiffness k_j (N/m) and slip displacement d_j (m) of the Maxwell-slip elements.

    A Maxwell-slip bank's virgin curve is sigma(x) = sum_j k_j min(x, d_j), so its tangent
    stiffness is the stiffness of the elements with d_j > x.  The target tangent is
    k1 + k2 exp(-beta x) until sigma reaches the slide's friction at x_b, zero beyond: a
    continuous density k2 beta exp(-beta d) of slip displacements on (0, x_b) plus the rest of
    the stiffness, k1 + k2 exp(-beta x_b), slipping at x_b (spread +-30 % so the transition to
    gross sliding is rounded, as in a real slide).  Elements take equal shares of each part.
    """
    k1, k2, beta, fs = p.k1_N_per_m, p.k2_N_per_m, p.beta_per_m, p.slide_friction_N

    def virgin(x):
        return k1 * x + k2 / beta * (1 - math.exp(-beta * x))

    lo, hi = 0.0, fs / k1 if k1 > 0 else 10 * fs / (k1 + k2)
    for _ in range(200):                       # x_b: where the designed curve reaches fs
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if virgin(mid) < fs else (lo, mid)
    xb = 0.5 * (lo + hi)
    n2 = max(4, (p.elements * 2) // 3)
    n1 = max(2, p.elements - n2)
    cont = k2 * (1 - math.exp(-beta * xb))     # stiffness that slips before x_b
    q = (np.arange(n2) + 0.5) / n2             # equal-stiffness quantiles of the truncated law
    d2 = -np.log1p(-q * (1 - math.exp(-beta * xb))) / beta
    kk2 = np.full(n2, cont / n2)
    d1 = xb * np.linspace(0.7, 1.3, n1)
    kk1 = np.full(n1, (k1 + k2 * math.exp(-beta * xb)) / n1)
    k = np.concatenate([kk2, kk1])
    d = np.concatenate([d2, d1])
    # discretisation: scale so the fully slipped force is exactly the slide's friction
    k *= fs / float(np.sum(k * d))
    return k, d


@dataclass
class PreSliding:
    """State of the slide's pre-sliding contact. ``update`` is explicit in time."""

    params: PreslidingParams
    k: np.ndarray = field(init=False)
    d: np.ndarray = field(init=False)
    z: np.ndarray = field(init=False)
    xe_last: float = 0.0
    plastic_committed_m: float = 0.0
    plastic_excursion_m: float = 0.0
    excursion_sign: float = 0.0

    def __post_init__(self) -> None:
        self.k, self.d = element_bank(self.params)
        self.z = np.zeros_like(self.k)
        self._d_in = self.d * (1 - 1e-9)
        self._neg_d = -self.d
        self._buf = np.empty_like(self.k)
        self._k_sum = float(self.k.sum())
        self._force: float | None = 0.0
        self._tangent: dict = {}

    # -- elastic bank -----------------------------------------------------------------
    def elastic_force(self) -> float:
        """sigma of the elastic bank, N."""
        if self._force is None:
            self._force = float(self.k @ self.z)
        return self._force

    def tangent_for(self, direction: float) -> float:
        """Stiffness of the elements that stick for a small move in ``direction``, N/m."""
        t = self._tangent.get(direction)
        if t is None:
            z = self.z
            # an element sticks unless it sits at its slip limit on the side it moves towards
            at_limit = (z >= self._d_in) if direction > 0 else (z <= -self._d_in)
            t = self._tangent[direction] = self._k_sum - float(self.k @ at_limit)
        return t

    def force_if_moved(self, dxe: float) -> float:
        """Bank force after a further elastic displacement dxe, without changing state (the
        clip of z + dxe to +-d done in place: the static solve's bisection calls it ~40 times
        a step, and np.clip's own overhead was two thirds of it)."""
        buf = self._buf
        np.add(self.z, dxe, out=buf)
        np.minimum(buf, self.d, out=buf)
        np.maximum(buf, self._neg_d, out=buf)
        return float(self.k @ buf)

    @property
    def plastic_m(self) -> float:
        return self.plastic_committed_m + self.plastic_excursion_m

    def set_position(self, x_m: float) -> None:
        """Feed a new slide position; the bank sees the elastic part x - x_p."""
        xe = x_m - self.plastic_m
        dx = xe - self.xe_last
        if dx != 0.0:
            z = self.z
            z += dx
            np.minimum(z, self.d, out=z)
            np.maximum(z, self._neg_d, out=z)
            self.xe_last = xe
            self._force = None
            self._tangent = {}

    def creep(self, dt_s: float) -> bool:
        """Advance the plastic element by dt at the present sigma; True while it flows."""
        p = self.params
        if p.lambda_m <= 0 or p.alpha_per_s <= 0:
            return False
        sigma = self.elastic_force()
        if sigma == 0.0:
            return False
        s = 1.0 if sigma > 0 else -1.0
        if s != self.excursion_sign:
            # a new load excursion: what flowed so far is irreversible
            self.plastic_committed_m += self.plastic_excursion_m
            self.plastic_excursion_m = 0.0
            self.excursion_sign = s
        target = p.lambda_m * abs(sigma) ** p.n
        done = abs(self.plastic_excursion_m)
        if target <= done * (1 + 1e-9):
            return False
        step = (target - done) * -math.expm1(-p.alpha_per_s * dt_s)
        self.plastic_excursion_m += s * step
        return step > 1e-15

    def is_quiet(self, sigma_tol_N: float = 1e-6) -> bool:
        """No force in the bank and nothing flowing: the contact is at rest."""
        return abs(self.elastic_force()) < sigma_tol_N


def solve_static(ps: PreSliding, load_N: float, tol_N: float = 1e-9) -> float:
    """Elastic displacement increment that balances ``load_N`` against the bank (no state change).

    The bank force is monotone in the increment; bisection on a bracket.  Loads beyond the
    slide's friction cannot be balanced: returns None-equivalent via ValueError.
    """
    f0 = ps.elastic_force()
    target = load_N
    if abs(target) >= float(np.sum(ps.k * ps.d)) * (1 - 1e-12):
        raise ValueError("load exceeds the slide's friction: gross sliding")
    span = 2 * float(ps.d.max()) + abs(target - f0) / max(ps.k.sum(), 1.0)
    lo, hi = -span, span
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        if ps.force_if_moved(mid) < target:
            lo = mid
        else:
            hi = mid
        if hi - lo < 1e-16:
            break
    return 0.5 * (lo + hi)


class SlideRig:
    """The slide alone under a load applied to it (the paper's static and dynamic tests).

    ``quasi_static(load_N, hold_s)`` applies a load and holds it with creep (no inertia);
    ``dynamic(load_fn, duration_s)`` integrates m x'' = Q(t) - sigma - c_s x' (release test).
    """

    def __init__(self, params: PreslidingParams, micro_multiplier: float = 1.0):
        self.params = params
        self.ps = PreSliding(params)
        self.mult = micro_multiplier
        self.x = 0.0
        self.v = 0.0
        self.t = 0.0

    def quasi_static(self, load_N: float, hold_s: float = 0.0, dt_s: float = 0.01):
        """Displacement after applying ``load_N`` and holding it ``hold_s``; returns the history
        (t, x) during the hold as arrays."""
        ts, xs = [], []
        steps = max(1, int(round(hold_s / dt_s))) if hold_s > 0 else 1
        for i in range(steps):
            dxe = solve_static(self.ps, load_N / self.mult)
            self.x = self.ps.xe_last + dxe + self.ps.plastic_m
            self.ps.set_position(self.x)
            if hold_s > 0:
                self.ps.creep(dt_s)
                self.t += dt_s
            ts.append(self.t)
            xs.append(self.x)
        # settle the elastic part after the last creep increment
        dxe = solve_static(self.ps, load_N / self.mult)
        self.x = self.ps.xe_last + dxe + self.ps.plastic_m
        self.ps.set_position(self.x)
        return np.asarray(ts), np.asarray(xs)

    def dynamic(self, load_fn, duration_s: float, dt_s: float = 2e-5):
        """Integrate the slide with inertia and damping (semi-implicit Euler); returns t, x."""
        m, c = self.params.slide_mass_kg, self.params.damping_Ns_per_m
        n = int(round(duration_s / dt_s))
        ts = np.empty(n)
        xs = np.empty(n)
        for i in range(n):
            sigma = self.mult * self.ps.elastic_force()
            acc = (load_fn(self.t) - sigma - c * self.v) / m
            self.v += acc * dt_s
            self.x += self.v * dt_s
            self.ps.set_position(self.x)
            self.ps.creep(dt_s)
            self.t += dt_s
            ts[i], xs[i] = self.t, self.x
        return ts, xs
