"""Open a Stage for a profile and a backend name ("sim"; a serial URL later)."""

from __future__ import annotations

from nanopos_cli.backends.base import LoadRig, Stage
from nanopos_cli.config.params import drive_params, limits_of, plant_params
from nanopos_cli.config.profile import StageProfile
from nanopos_cli.errors import SpecError
from nanopos_cli.physics.sensor import SensorParams


def open_stage(profile: StageProfile, backend: str = "sim", seed: int = 0,
               start_m: float = 0.0) -> Stage:
    """The stage of ``backend``: "sim" (the in-process simulator of ``profile``) or a serial
    URL (a device path, socket://HOST:PORT, spy://...: the real stage, or ``nanopos
    emulate``).  ``seed`` and ``start_m`` begin a simulated world (in process, or on an
    emulator through its simulator channel); a real stage stays where it is and procedures
    move it to their start positions.  The profile's limits are set on the device, which
    enforces them during motion."""
    if backend == "sim":
        from nanopos_cli.backends.sim import SimStage
        s = profile.sensor
        stage = SimStage(plant_params(profile), drive_params(profile),
                         SensorParams(s.resolution, s.noise_rms, s.sample_rate),
                         limits_of(profile), seed=seed, start_m=start_m, name=profile.name)
        stage.world = profile
        return stage
    if not is_url(backend):
        raise SpecError(f"backend {backend!r}: 'sim', or the address of a stage (a device path "
                        f"such as /dev/ttyUSB0, or socket://HOST:PORT)", field="backend")
    from nanopos_cli.backends.serial_stage import SerialStage
    stage = SerialStage(backend, limits_of(profile), profile.sensor.resolution)
    if stage.is_simulated:
        try:
            stage.reset_world(seed, start_m)
        except BaseException:
            stage.link.close()
            raise
    return stage


def is_url(backend: str) -> bool:
    """A serial address: a device path or a pyserial URL."""
    return "://" in backend or backend.startswith(("/dev/", "COM", "\\\\.\\"))


def open_load_rig(profile: StageProfile, backend: str = "sim", seed: int = 0) -> LoadRig:
    """The rig of the static load tests: the slide of ``profile`` under weights."""
    if backend == "sim":
        from nanopos_cli.backends.slide import SimSlide
        return SimSlide(profile, seed)
    if not is_url(backend):
        raise SpecError(f"backend {backend!r}: 'sim' or the address of a stage",
                        field="backend")
    from nanopos_cli.backends.serial_rig import SerialLoadRig
    return SerialLoadRig(backend, seed)
