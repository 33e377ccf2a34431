"""Each reported pre-sliding feature has a test that fails when the feature is missing."""
from dataclasses import replace

import numpy as np
import pytest

from nanopos_cli.physics.presliding import PreslidingParams, SlideRig

P = PreslidingParams()
NO_CREEP = replace(P, alpha_per_s=0.0)


def _load_unload(params, f_max, n=40):
    rig = SlideRig(params)
    f_up = np.linspace(0, f_max, n)[1:]
    up = []
    for f in f_up:
        rig.quasi_static(f)
        up.append(rig.x)
    f_dn = np.linspace(f_max, 0, n)[1:]
    dn = []
    for f in f_dn:
        rig.quasi_static(f)
        dn.append(rig.x)
    return f_up, np.array(up), f_dn, np.array(dn)


def _stiffness_ratio(f, x):
    """End over start tangent stiffness of a branch."""
    k0 = (f[1] - f[0]) / (x[1] - x[0])
    k1 = (f[-1] - f[-2]) / (x[-1] - x[-2])
    return k1 / k0


def test_loading_is_nonlinear():
    f, x, _, _ = _load_unload(NO_CREEP, 0.6)
    assert _stiffness_ratio(f, x) < 0.2           # softens from k1+k2 towards k1
    # and a linear spring would fail this test:
    lin = replace(NO_CREEP, k2_N_per_m=1e-6, slide_friction_N=100.0)
    f2, x2, _, _ = _load_unload(lin, 0.6)
    assert _stiffness_ratio(f2, x2) == pytest.approx(1.0, rel=1e-3)


def test_unloading_slope_independent_of_start_and_near_linear():
    slopes = []
    for f_max in (0.3, 0.6, 0.9):
        fu, xu, fd, xd = _load_unload(NO_CREEP, f_max, n=80)
        k_unload0 = (f_max - fd[0]) / (xu[-1] - xd[0])
        slopes.append(k_unload0)
        # much closer to linear than the loading branch over the same forces
        ratio_unload = abs(_stiffness_ratio(fd[::-1], xd[::-1]))
        assert ratio_unload > 3 * _stiffness_ratio(fu, xu)
    assert np.ptp(slopes) / np.mean(slopes) < 0.02
    assert np.mean(slopes) == pytest.approx(P.k1_N_per_m + P.k2_N_per_m, rel=0.02)


def test_residual_displacement_after_unloading():
    res = [_load_unload(NO_CREEP, f)[3][-1] for f in (0.3, 0.6)]
    assert res[0] > 10e-9 and res[1] > res[0]
    # a purely elastic contact (no slip) returns to zero
    elastic = replace(NO_CREEP, beta_per_m=1.0, slide_friction_N=1e7, lambda_m=0.0)
    assert abs(_load_unload(elastic, 0.6)[3][-1]) < 1e-12


def test_creep_under_constant_load():
    rig = SlideRig(P)
    t, x = rig.quasi_static(0.6, hold_s=5.0, dt_s=0.01)
    early, late = x[10] - x[0], x[-1] - x[-11]
    assert x[-1] - x[0] > 5e-9                 # it creeps ...
    assert late < early                        # ... ever more slowly
    rig2 = SlideRig(NO_CREEP)
    t2, x2 = rig2.quasi_static(0.6, hold_s=5.0, dt_s=0.01)
    assert np.ptp(x2) < 1e-12                  # without the plastic element: no creep


def _release(params):
    """Ramp to a load, then remove it suddenly (the paper's release test)."""
    rig = SlideRig(params)
    rig.quasi_static(0.01)                      # small: elastic, no element slips
    t, x = rig.dynamic(lambda t: 0.0, 0.03, dt_s=2e-6)
    return t, x - x[-1]


def _log_decrement(x):
    peaks = [i for i in range(1, len(x) - 1) if x[i] > x[i - 1] and x[i] >= x[i + 1]
             and x[i] > 0]
    a = x[peaks[0]]
    b = x[peaks[1]]
    delta = np.log(a / b)
    return delta / np.sqrt(4 * np.pi ** 2 + delta ** 2)


def test_damping_from_release():
    params = replace(P, alpha_per_s=0.0, damping_Ns_per_m=300.0)
    t, x = _release(params)
    zeta = _log_decrement(x)
    k = params.k1_N_per_m + params.k2_N_per_m
    expect = params.damping_Ns_per_m / (2 * np.sqrt(k * params.slide_mass_kg))
    assert zeta == pytest.approx(expect, rel=0.15)
    t0, x0 = _release(replace(params, damping_Ns_per_m=0.0))
    # no c_s: hardly any decay (only the hysteresis of elements that slip)
    assert _log_decrement(x0) < 0.3 * zeta
