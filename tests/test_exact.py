"""physics/exact.py: compiled arithmetic that gives Python's numbers bit for bit."""

import math
from fractions import Fraction

import numpy as np

from nanopos_cli.physics.exact import fma, pow_, round_sig
from nanopos_cli.physics.jit import njit


@njit()
def _fma(a, b, c):
    return fma(a, b, c)


@njit()
def _pow(x, y):
    return pow_(x, y)


def test_fma_rounds_once():
    rng = np.random.default_rng(1)
    fused = 0
    for a, b, c in (rng.normal(size=(5000, 3)) * 10.0 ** rng.integers(-4, 4, (5000, 3))):
        a, b, c = float(a), float(b), float(c)
        assert _fma(a, b, c) == float(Fraction(a) * Fraction(b) + Fraction(c))
        fused += _fma(a, b, c) != a * b + c
    assert fused > 100


def test_pow_is_pythons():
    """Python's x ** 2 and x ** 0.5 (libm's pow), which are not x * x and sqrt(x) for about
    0.1 % of arguments: here bit for bit, and the test's arguments include such cases."""
    rng = np.random.default_rng(2)
    xs = np.exp(rng.uniform(math.log(1e-5), math.log(10.0), 100_000)).tolist()
    assert all(_pow(x, 2.0) == x ** 2 and _pow(x, 0.5) == x ** 0.5 for x in xs)
    assert sum(x * x != x ** 2 for x in xs) > 10
    assert sum(math.sqrt(x) != x ** 0.5 for x in xs) > 10


def test_round_sig_is_pythons_decimal():
    """float(f"{x:.{d}g}") for random forces and widths, and at and beside decimal ties."""
    rng = np.random.default_rng(3)
    xs = np.exp(rng.uniform(math.log(1e-6), math.log(1e5), 50_000)).tolist()
    for d in (3, 4):
        assert all(round_sig(x, d) == float(f"{x:.{d}g}") for x in xs)
        assert all(round_sig(-x, d) == float(f"{-x:.{d}g}") for x in xs[:1000])
    for d in (2, 3, 4):
        for n in range(10 ** (d - 1), 10 ** d, 7):
            for j in range(8):
                x = (n + 0.5) * 2.0 ** -j           # exactly representable, ties at j = 0
                for y in (x, math.nextafter(x, 0.0), math.nextafter(x, math.inf)):
                    assert round_sig(y, d) == float(f"{y:.{d}g}"), (y, d)
    assert round_sig(0.0, 3) == 0.0 and round_sig(0.125, 2) == 0.12 and \
        round_sig(0.375, 2) == 0.38
