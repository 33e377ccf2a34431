"""Open a Stage for a profile and a backend name ("sim"; a serial URL later)."""

from __future__ import annotations

from nanopos_cli.backends.base import LoadRig, Stage
from nanopos_cli.config.params import drive_params, limits_of, plant_params
from nanopos_cli.config.profile import StageProfile
from nanopos_cli.errors import SpecError
from nanopos_cli.physics.sensor import SensorParams


def open_stage(profile: StageProfile, backend: str = "sim", seed: int = 0,
               start_m: float = 0.0) -> Stage:
    if backend == "sim":
        from nanopos_cli.backends.sim import SimStage
        s = profile.sensor
        return SimStage(plant_params(profile), drive_params(profile),
                        SensorParams(s.resolution, s.noise_rms, s.sample_rate),
                        limits_of(profile), seed=seed, start_m=start_m, name=profile.name)
    raise SpecError(f"backend {backend!r} is not available yet (only 'sim')", field="backend")


def open_load_rig(profile: StageProfile, backend: str = "sim", seed: int = 0) -> LoadRig:
    """The rig of the static load tests: the slide of ``profile`` under weights."""
    if backend == "sim":
        from nanopos_cli.backends.slide import SimSlide
        return SimSlide(profile, seed)
    raise SpecError(f"backend {backend!r} is not available for load tests yet (only 'sim')",
                    field="backend")
