"""Recorded motion on the simulator: the device's tracking loop and IDIM on the record."""
import numpy as np
import pytest

from nanopos_cli.config.loading import load_profile
from nanopos_cli.estimators.inverse_dynamics import InverseDynamics
from nanopos_cli.procedures.track import emps_reference, record_motion


def test_emps_like_record_identifies_its_profile():
    prof = load_profile("emps-like").model
    ref = emps_reference()
    log = record_motion(prof, ref, seed=0)
    assert np.max(np.abs(log["position_m"] - ref)) < 5e-3          # it tracks
    e = InverseDynamics().fit(log["time_s"], log["position_m"], log["force_N"])
    assert e.params_["mass_kg"] == pytest.approx(prof.mass, rel=0.01)
    assert e.params_["viscous_Ns_per_m"] == pytest.approx(prof.friction.viscous, rel=0.01)
    assert e.params_["coulomb_friction_N"] == pytest.approx(prof.friction.coulomb, rel=0.01)
    log2 = record_motion(prof, ref, seed=0)
    assert np.array_equal(log["force_N"], log2["force_N"])      # deterministic


def test_track_refuses_reference_beyond_travel():
    from nanopos_cli.backends.factory import open_stage
    from nanopos_cli.errors import LimitError
    stage = open_stage(load_profile("emps-like").model, "sim")
    with pytest.raises(LimitError, match="outside the travel"):
        stage.track(np.linspace(0, 0.5, 100), 1000, 160, 8000, 300)
    assert stage.now() == 0.0
