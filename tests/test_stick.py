"""Exact stick-slip: no motion below F_s, no drift while stuck, determinism for a seed."""
import numpy as np
import pytest

from nanopos_cli.backends.base import Settle
from nanopos_cli.backends.factory import open_stage


@pytest.mark.parametrize("fraction", [0.5, 0.99])
@pytest.mark.parametrize("sign", [1.0, -1.0])
def test_held_below_static_friction_does_not_move(paper, fraction, sign):
    stage = open_stage(paper, "sim", seed=11)
    # the scatter can lower F_s to (1 - 0.15) F_s at worst: hold below that
    force = sign * fraction * 0.85 * paper.friction.static
    x0 = stage.true_position()
    op = stage.hold_force(force, 600.0, record_dt_s=0.5)
    assert op.samples["time_s"][-1] == pytest.approx(600.0, rel=1e-6)
    assert np.all(op.samples["position_true_m"] == x0)
    noise = paper.sensor.noise_rms
    meas = op.samples["position_m"]
    assert np.max(np.abs(meas - x0)) <= paper.sensor.resolution + 6 * noise


def test_above_static_friction_moves(paper_macro):
    stage = open_stage(paper_macro, "sim")
    op = stage.hold_force(1.01 * paper_macro.friction.static, 1.0)
    assert op.displacement_m > 1e-7


def test_stuck_after_pulse_no_drift(paper_macro):
    stage = open_stage(paper_macro, "sim")
    stage.pulse(342.5, 0.05, Settle(timeout_s=10))
    x = stage.true_position()
    stage.hold_force(0.0, 600.0)
    assert stage.true_position() == x


def _trajectory(paper, seed):
    stage = open_stage(paper, "sim", seed=seed)
    ops = [stage.pulse(342.5, 0.05), stage.pulse(-342.5, 0.03),
           stage.p_move(20e-6, 1e8, 600.0)]
    return np.concatenate([np.column_stack([op.samples[c] for c in sorted(op.samples)])
                           for op in ops])


def test_same_seed_same_trajectory_bit_for_bit(paper):
    a, b = _trajectory(paper, 5), _trajectory(paper, 5)
    assert a.shape == b.shape and np.array_equal(a, b)


def test_other_seed_other_trajectory(paper):
    a, b = _trajectory(paper, 5), _trajectory(paper, 6)
    assert a.shape != b.shape or not np.array_equal(a, b)


def test_simulator_never_sleeps(paper, monkeypatch):
    import time
    monkeypatch.setattr(time, "sleep", lambda *_: (_ for _ in ()).throw(AssertionError("slept")))
    stage = open_stage(paper, "sim")
    stage.hold_force(0.0, 3600.0)
    assert stage.now() == pytest.approx(3600.0)


def test_voltage_mode_gives_current_and_motion(paper_macro):
    stage = open_stage(paper_macro, "sim")
    op = stage.hold_voltage(6.0, 5.0, record_dt_s=0.05)
    i = op.samples["current_A"]
    assert op.displacement_m > 0
    # at steady speed the motor current balances friction: K_t G eta i = F_c + c v
    v = np.gradient(op.samples["position_true_m"], op.samples["time_s"])[-10:].mean()
    from nanopos_cli.config.params import drive_params
    force = drive_params(paper_macro).force_per_amp_N_per_A * i[-1]
    assert force == pytest.approx(152 + 967167 * v, rel=1e-2)
