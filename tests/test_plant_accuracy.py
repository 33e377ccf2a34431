"""The simulator's position-, speed- and time-dependent forces during a slide are second-order
accurate in the slip step: they are taken at the step's midpoint (predicted from its start).
Held at the start of each step, a position function lags half a step, a first-order error that
a diagnosis of the record then reads as a ripple in quadrature proportional to the speed."""
import numpy as np
import pytest
from scipy.integrate import solve_ivp

from nanopos_cli.physics.effects import Cogging, Effects, ForceMap, StribeckRise
from nanopos_cli.physics.friction import MacroFriction
from nanopos_cli.physics.plant import Plant, PlantParams

M, FC, C = 95.0, 20.0, 200.0
COG = Cogging(amplitude_N=1.0, period_m=1e-3, phase_rad=0.3)
STRIBECK = StribeckRise(extra_N=0.5, velocity_m_per_s=4e-3)
FMAP = ForceMap(positions_m=(0.0, 0.6e-3, 1.4e-3, 2.2e-3, 3.5e-3),
                forces_N=(0.0, 0.8, -0.6, 0.4, 0.0))
# slow enough (3 to 13 mm/s) that the slip step is set by the travel per step
DRIVE, V0, T_END = 21.6, 5e-3, 0.4


def _world(effect: str):
    return {"cogging": Effects(cogging=COG), "stribeck": Effects(stribeck_rise=STRIBECK),
            "force_map": Effects(force_map=FMAP)}[effect]


TIMES = np.linspace(0.01, T_END, 40)


def _reference(effects: Effects) -> np.ndarray:
    """The same slide by an adaptive Runge-Kutta at tight tolerance (it slides forward
    throughout), positions at TIMES."""
    fr = MacroFriction(FC, FC, C)

    def rhs(_t, y):
        x, v = y
        level = fr.sliding_level(v) + (effects.stribeck_rise.level(v)
                                       if effects.stribeck_rise else 0.0)
        ext = sum(e.force(x) for e in (effects.cogging, effects.force_map) if e is not None)
        return [v, (DRIVE + ext - C * v - level) / M]

    sol = solve_ivp(rhs, (0.0, T_END), [0.0, V0], t_eval=TIMES, method="DOP853", rtol=1e-12,
                    atol=1e-15)
    return sol.y[0]


def _simulated(effects: Effects) -> np.ndarray:
    plant = Plant(PlantParams(mass_kg=M, friction=MacroFriction(FC, FC, C), effects=effects))
    plant.start_sliding(V0)
    out = []
    for t in TIMES:
        plant.advance(DRIVE, t - plant.t)
        out.append(plant.x)
    return np.array(out)


@pytest.mark.parametrize("effect", ["cogging", "stribeck", "force_map"])
def test_slip_forces_are_taken_within_the_step(effect):
    """Measured: the largest position error along a 3 mm slide, 0.64 nm (cogging), 0.01 nm
    (Stribeck), 0.14 nm (force map) with the midpoint rule; held at the step's start 148 nm,
    27 nm, and 3.2 um for the force map (then integrated as if it were constant)."""
    eff = _world(effect)
    err = np.abs(_simulated(eff) - _reference(eff))
    assert np.all(np.isfinite(err))
    assert err.max() < 2e-9, err.max()
