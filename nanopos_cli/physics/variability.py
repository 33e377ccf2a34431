"""Friction scatter with position and time, deterministic for a seed (paper: up to +-15 %
macro, +-6 % pre-sliding).

Each multiplier is 1 + A [0.7 p(x) + 0.3 q(t)], with |p|, |q| <= 1 so the friction never leaves
1 +- A.  p is a random Fourier series on the travel (6 of the harmonics L/k, k = 1..12, of the
travel length L, random phases and weights): its mean over the travel is zero, so a profile's
friction values are the stage's mean values.  q is a sum of sinusoids with periods of 20 s to
600 s (temperature, lubricant).  The multipliers are re-evaluated when the position has moved
0.5 um or the time 50 ms since the last evaluation: with wavelengths of 0.8 mm and more and
periods of 20 s and more, that changes the friction by less than 0.05 %, and it is
deterministic.
"""

from __future__ import annotations

import math

import numpy as np


class _Smooth:
    def __init__(self, rng: np.random.Generator, lo: float, hi: float, terms: int = 6):
        self.freq = 2 * math.pi / np.exp(rng.uniform(math.log(lo), math.log(hi), terms))
        self.phase = rng.uniform(0, 2 * math.pi, terms)
        w = rng.uniform(0.3, 1.0, terms)
        self.w = w / w.sum()
        self._terms = tuple(zip(self.w.tolist(), self.freq.tolist(), self.phase.tolist()))

    def __call__(self, u: float) -> float:
        cos = math.cos
        return sum(w * cos(f * u + ph) for w, f, ph in self._terms)


class _Fourier(_Smooth):
    def __init__(self, rng: np.random.Generator, length: float, terms: int = 6, kmax: int = 12):
        k = rng.choice(np.arange(1, kmax + 1), size=terms, replace=False)
        self.freq = 2 * math.pi * k / length
        self.phase = rng.uniform(0, 2 * math.pi, terms)
        w = rng.uniform(0.3, 1.0, terms)
        self.w = w / w.sum()
        self._terms = tuple(zip(self.w.tolist(), self.freq.tolist(), self.phase.tolist()))


class Variability:
    def __init__(self, seed: int, macro_amplitude: float, micro_amplitude: float,
                 travel_m: float = 10e-3):
        rng = np.random.default_rng([seed, 0x5CA7])
        self.macro_amplitude = macro_amplitude
        self.micro_amplitude = micro_amplitude
        self._mx, self._mt = _Fourier(rng, travel_m), _Smooth(rng, 20.0, 600.0)
        self._ux, self._ut = _Fourier(rng, travel_m), _Smooth(rng, 20.0, 600.0)
        self._mc: tuple | None = None
        self._uc: tuple | None = None

    DX, DT = 0.5e-6, 0.05

    def term_table(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Weights, angular frequencies and phases of the four smooth functions (rows: macro
        in x, macro in t, micro in x, micro in t), for the compiled plant."""
        rows = (self._mx, self._mt, self._ux, self._ut)
        return tuple(np.array([getattr(r, a) for r in rows], dtype=float)
                     for a in ("w", "freq", "phase"))

    def macro(self, x_m: float, t_s: float) -> float:
        if self.macro_amplitude == 0:
            return 1.0
        c = self._mc
        if c is not None and abs(x_m - c[0]) < self.DX and abs(t_s - c[1]) < self.DT:
            return c[2]
        v = 1.0 + self.macro_amplitude * (0.7 * self._mx(x_m) + 0.3 * self._mt(t_s))
        self._mc = (x_m, t_s, v)
        return v

    def micro(self, x_m: float, t_s: float) -> float:
        if self.micro_amplitude == 0:
            return 1.0
        c = self._uc
        if c is not None and abs(x_m - c[0]) < self.DX and abs(t_s - c[1]) < self.DT:
            return c[2]
        v = 1.0 + self.micro_amplitude * (0.7 * self._ux(x_m) + 0.3 * self._ut(t_s))
        self._uc = (x_m, t_s, v)
        return v
