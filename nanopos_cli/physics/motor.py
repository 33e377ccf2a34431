"""DC motor, gear and lead screw: the drive that turns voltage into force on the slide axis.

V = R i + L di/dt + K_e w,  w = G v,  force on the slide axis F = eta K_t G i,
with G = 2 pi N_gear / p_lead (motor rad per metre of slide travel).
In force mode the amplifier sets the current for the commanded force, so current and voltage
exist to be measured in both modes.
"""

from __future__ import annotations

import math
from dataclasses import dataclass


@dataclass(frozen=True)
class DriveParams:
    resistance_ohm: float = 10.0
    inductance_H: float = 5e-3
    torque_constant_Nm_per_A: float = 5e-3
    emf_constant_Vs_per_rad: float = 5e-3
    gear_ratio: float = 100.0
    lead_m: float = 1e-3
    efficiency: float = 0.9
    max_voltage_V: float = 24.0

    @property
    def G_rad_per_m(self) -> float:
        return 2 * math.pi * self.gear_ratio / self.lead_m

    @property
    def force_per_amp_N_per_A(self) -> float:
        return self.efficiency * self.torque_constant_Nm_per_A * self.G_rad_per_m

    @property
    def emf_damping_Ns_per_m(self) -> float:
        """Back-EMF damping on the slide axis when voltage is the input, eta Kt Ke G^2 / R."""
        return (self.efficiency * self.torque_constant_Nm_per_A * self.emf_constant_Vs_per_rad
                * self.G_rad_per_m ** 2 / self.resistance_ohm)


class Motor:
    """Electrical state of the drive.  ``force_mode`` or ``voltage_mode`` each step."""

    def __init__(self, params: DriveParams):
        self.p = params
        self.current_A = 0.0
        self.voltage_V = 0.0
        # the amplifier's constants (params is frozen): force per ampere, back-EMF per m/s
        self._f_per_a = params.force_per_amp_N_per_A
        self._ke_g = params.emf_constant_Vs_per_rad * params.G_rad_per_m

    def force_mode(self, force_N: float, velocity_m_per_s: float) -> float:
        p = self.p
        i = force_N / self._f_per_a
        self.voltage_V = p.resistance_ohm * i + self._ke_g * velocity_m_per_s
        self.current_A = i
        return force_N

    def stiff(self, mass_kg: float, dt_s: float = 1e-3) -> bool:
        """True when the back-EMF damping is too strong for ``voltage_mode`` steps of dt_s
        (c_emf dt / M > 0.2): then ``quasi_static`` folds it into the plant's damping."""
        return self.p.emf_damping_Ns_per_m * dt_s / mass_kg > 0.2

    def quasi_static(self, voltage_V: float, velocity_m_per_s: float) -> float:
        """Voltage drive with the current at its steady value (L/R short against the step):
        F = eta Kt G (V - Ke G v) / R.  Returns the force at zero speed, F0; the force on the
        stage is F0 - emf_damping v (the plant integrates that part).  Sets current, voltage."""
        p = self.p
        v = max(-p.max_voltage_V, min(p.max_voltage_V, voltage_V))
        self.current_A = (v - p.emf_constant_Vs_per_rad * p.G_rad_per_m * velocity_m_per_s) / \
            p.resistance_ohm
        self.voltage_V = v
        return p.force_per_amp_N_per_A * v / p.resistance_ohm

    def voltage_mode(self, voltage_V: float, velocity_m_per_s: float, dt_s: float) -> float:
        """Advance the current over dt at the given voltage (exact for constant speed); force."""
        p = self.p
        v = max(-p.max_voltage_V, min(p.max_voltage_V, voltage_V))
        i_inf = (v - p.emf_constant_Vs_per_rad * p.G_rad_per_m * velocity_m_per_s) / \
            p.resistance_ohm
        if p.inductance_H > 0:
            self.current_A = i_inf + (self.current_A - i_inf) * math.exp(
                -dt_s * p.resistance_ohm / p.inductance_H)
        else:
            self.current_A = i_inf
        self.voltage_V = v
        return p.force_per_amp_N_per_A * self.current_A
