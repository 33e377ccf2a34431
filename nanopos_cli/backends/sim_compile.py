"""The simulator's kernels compiled (or loaded from the cache): every kind of operation run
briefly on a small stage, and a marker left in the kernel cache that says it is done
(physics/kernel_cache.py).  The package's build runs it (setup.py), so an installed nanopos
starts compiled; where it does not (another machine's build, an editable checkout), the
first command runs it and says so."""

from __future__ import annotations

import time

from nanopos_cli.physics import kernel_cache

KERNELS = "nanopos_cli.backends.sim_loops"     # the module whose digest names the marker
COMPILE_S = 20                                 # what it takes on a 2-core machine (README)


def compiled() -> bool:
    """The simulator's kernels are in the cache for these sources."""
    return kernel_cache.is_compiled(KERNELS)


def _stage():
    """A small stage with every part the kernels take (pre-sliding, a drive, a noisy,
    quantised sensor), built from the physics alone: the build compiles it without the
    profiles' YAML and pydantic models.  The kernels' types do not depend on the values."""
    from nanopos_cli.backends.sim import SimStage
    from nanopos_cli.config.limits import Limits
    from nanopos_cli.physics.friction import MacroFriction
    from nanopos_cli.physics.motor import DriveParams
    from nanopos_cli.physics.plant import PlantParams
    from nanopos_cli.physics.presliding import PreslidingParams
    from nanopos_cli.physics.sensor import SensorParams
    plant = PlantParams(mass_kg=723.0, friction=MacroFriction(274.0, 152.0, 961.0),
                        presliding=PreslidingParams(), macro_scatter=0.1, micro_scatter=0.1)
    return SimStage(plant, DriveParams(), SensorParams(), Limits(-0.1, 0.1, 1000.0, 24.0))


def compile_all() -> float:
    """Compile (or load) every simulator kernel; the seconds it took."""
    import numpy as np

    from nanopos_cli.backends.base import Brake, Settle
    t0 = time.perf_counter()
    stage = _stage()
    f = 350.0
    stage.pulse(f, 0.01, Settle(window_s=0.2, tol_m=4e-9, timeout_s=1.0))
    stage.p_move(stage.read_position(1) + 1e-6, 1e8, f, Settle(0.05, 1e-8), 0.2,
                 brake=Brake(1e-3, 1e4, 1e-7))
    stage.hold_force(0.0, 0.05, record_dt_s=1e-3)
    stage.hold_voltage(0.1, 0.01, record_dt_s=0.005)
    stage.ramp_force(1e5, 1.2 * f, record_dt_s=0.01)
    x = stage.read_position(1)
    stage.track(x + np.zeros(5), 1000.0, 100.0, 1e4, f)
    plant = stage.plant.clone()
    plant.pulse_response(f, 0.01, np.arange(3) * 0.01, 1.0)
    plant.static_friction(1.0)
    plant.contact_force()
    plant.external_force(0.0)
    plant.friction_factor(0.0, 0.0)
    plant.micro_factor(0.0, 0.0)
    kernel_cache.mark_compiled(KERNELS)
    return time.perf_counter() - t0


if __name__ == "__main__":           # the package's build runs this (setup.py)
    print(f"nanopos: simulator kernels compiled in {compile_all():.1f} s")
