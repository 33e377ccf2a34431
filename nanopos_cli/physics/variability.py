"""Friction scatter with position and time, deterministic for a seed (paper: up to +-15 %
macro, +-6 % pre-sliding).

Each multiplier is 1 + A [0.7 p(x) + 0.3 q(t)], where p and q are sums of sinusoids with random
wavelengths (20 um to 20 mm) or periods (20 s to 2000 s) and phases, normalised so that
|p|, |q| <= 1: the friction never leaves 1 +- A.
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


class Variability:
    def __init__(self, seed: int, macro_amplitude: float, micro_amplitude: float):
        rng = np.random.default_rng([seed, 0x5CA7])
        self.macro_amplitude = macro_amplitude
        self.micro_amplitude = micro_amplitude
        self._mx, self._mt = _Smooth(rng, 20e-6, 20e-3), _Smooth(rng, 20.0, 2000.0)
        self._ux, self._ut = _Smooth(rng, 20e-6, 20e-3), _Smooth(rng, 20.0, 2000.0)

    def macro(self, x_m: float, t_s: float) -> float:
        if self.macro_amplitude == 0:
            return 1.0
        return 1.0 + self.macro_amplitude * (0.7 * self._mx(x_m) + 0.3 * self._mt(t_s))

    def micro(self, x_m: float, t_s: float) -> float:
        if self.micro_amplitude == 0:
            return 1.0
        return 1.0 + self.micro_amplitude * (0.7 * self._ux(x_m) + 0.3 * self._ut(t_s))
