# The paper's stage reduced to the pure macro model of eqs. (1) and (3):
# mass, static/Coulomb/viscous friction only.  No pre-sliding, no scatter, no sensor noise,
# and an ideal reading (resolution 0): this profile checks the model against the closed form,
# not the sensor.  A 20 ms pulse moves 115 nm, which a 10 nm quantiser alone would misread by
# up to 4 %.  A pulse on this stage must agree with eq. (3); nanopos's tests check it.
name: paper-macro
description: Pure macro model of the paper's stage (eqs. 1 and 3).
mass: 0.723 Gg
friction:
  static: 274 N
  coulomb: 152 N
  viscous: 967167 N s/m
scatter:
  macro: 0
  micro: 0
drive:
  resistance: 10 Ohm
  inductance: 5 mH
  torque_constant: 5 mNm/A
  emf_constant: 5 mV s/rad
  gear_ratio: 100
  lead: 1 mm
  efficiency: 0.9
  max_voltage: 24 V
sensor:
  resolution: 0 nm       # ideal reading
  noise_rms: 0 nm
  sample_rate: 1 kHz
limits:
  travel_min: -5 mm
  travel_max: 5 mm
  max_force: 1000 N
  min_width: 1 ms
  max_width: 2 s
