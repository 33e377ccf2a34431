"""What a controller's model predicts at one position: static and Coulomb friction scaled by
the declared position-periodic modulation (and the static friction's rise with the dwell at
rest, where the model declares one), and the conservative force (cogging, preload spring,
force map) the drive must cancel there.  Only declared effects (``effects:`` in the profile)
count: an undeclared effect is, by definition, unknown to the controller."""

from __future__ import annotations

from dataclasses import dataclass

from nanopos_cli.config.params import effects_of
from nanopos_cli.config.profile import StageProfile
from nanopos_cli.physics.effects import DwellStiction


@dataclass(frozen=True)
class LocalModel:
    position_m: float
    friction_factor: float      # F_c(x) / F_c and F_s(x) / F_s
    static_N: float
    coulomb_N: float
    external_N: float           # cogging + spring acting on the stage at x (drive must add -F)
    declared: tuple[str, ...]
    dwell: DwellStiction | None = None

    def static_after(self, dwell_s: float) -> float:
        """Static friction after ``dwell_s`` at rest, against either direction of the last
        slide (a declared dwell stiction's rise and its reversal term; F_s without one)."""
        if self.dwell is None:
            return self.static_N
        return self.static_N + self.dwell.extra(dwell_s, reversed_=True)

    @property
    def bias_N(self) -> float:
        """Feed-forward that cancels the declared conservative force."""
        return -self.external_N


def local_model(profile: StageProfile, x_m: float) -> LocalModel:
    e = effects_of(profile, declared_only=True)
    factor = e.position_periodic.friction_factor(x_m) if e.position_periodic else 1.0
    if e.friction_map:
        factor *= e.friction_map.friction_factor(x_m)
    ext = 0.0
    if e.cogging:
        ext += e.cogging.force(x_m)
    if e.preload_spring:
        ext += e.preload_spring.force(x_m)
    if e.force_map:
        ext += e.force_map.force(x_m)
    f = profile.friction
    return LocalModel(x_m, factor, f.static * factor, f.coulomb * factor, ext, tuple(e.names()),
                      e.dwell_stiction)
