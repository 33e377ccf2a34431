"""The simulated slide under weights (the paper's bench rig for the static load tests), read by
the interferometer."""

from __future__ import annotations

import numpy as np

from nanopos_cli.backends.base import LoadRig
from nanopos_cli.config.profile import StageProfile
from nanopos_cli.errors import LimitError, SpecError
from nanopos_cli.physics.presliding import PreslidingParams, SlideRig
from nanopos_cli.physics.sensor import Interferometer, SensorParams
from nanopos_cli.physics.variability import Variability


class SimSlide(LoadRig):
    """The simulated slide under weights, read by the interferometer (averaged readings)."""

    def __init__(self, profile: StageProfile, seed: int):
        ps = profile.presliding
        if ps is None:
            raise SpecError(f"stage profile {profile.name!r} has no presliding section: "
                            "nothing to test", field="stage")
        self.params = PreslidingParams(ps.k1, ps.k2, ps.beta, ps.n, ps.lambda_, ps.alpha,
                                       ps.damping, ps.slide_friction, ps.slide_mass, ps.elements)
        var = Variability(seed, profile.scatter.macro, profile.scatter.micro,
                          profile.limits.travel_max - profile.limits.travel_min)
        self.mult = var.micro(0.0, 0.0)
        s = profile.sensor
        self.sensor = Interferometer(SensorParams(s.resolution, s.noise_rms, s.sample_rate),
                                     np.random.default_rng([seed, 0x51DE]))
        self.seed = seed
        self.slide_friction_N = ps.slide_friction      # what the profile declares
        self.identity = {"backend": "sim", "rig": "slide under weights", "stage": profile.name,
                         "seed": seed}
        self.reset()

    def reset(self):
        self.rig = SlideRig(self.params, self.mult)

    @property
    def friction_N(self) -> float:
        """The simulated slide's true breakaway load (the profile's times its scatter)."""
        return self.params.slide_friction_N * self.mult

    def truth(self) -> dict:
        return {"micro_factor": self.mult, "slide_friction_N": self.friction_N}

    def load(self, F: float, hold_s: float, dt_s: float = 0.05):
        """Apply F and hold; returns (t, x_measured) during the hold; raises on breakaway."""
        try:
            t, x = self.rig.quasi_static(F, hold_s=hold_s, dt_s=dt_s)
        except ValueError:
            raise LimitError("breakaway") from None
        xm = np.array([self.sensor.block(xi, ti, 50)[0] for ti, xi in zip(t, x)])
        return t, xm

    def release(self, F: float, duration_s: float = 0.03, dt_s: float = 2e-6):
        self.rig.quasi_static(F)
        t, x = self.rig.dynamic(lambda _t: 0.0, duration_s, dt_s)
        q = self.sensor.p.resolution_m
        # a fast analogue channel: the interferometer's noise, not its averaged reading
        noise = self.sensor.rng.normal(0, self.sensor.p.noise_rms_m, len(x))
        xm = x + noise
        if q > 0:
            xm = np.round(xm / q) * q
        return t, xm
