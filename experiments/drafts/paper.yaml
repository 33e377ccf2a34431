# A draft of the paper's stage for `nanopos commission`: what a lab knows before measuring
# (mass from the drive train, sensor, travel and force limits).  Friction, pre-sliding
# and the pulse model are what commissioning measures.
# nanopos commission --draft paper --stage paper   (the simulated world is --stage)
name: paper-commissioned
description: The paper's stage with pre-sliding, friction scatter and sensor noise. Commissioned by nanopos.
mass: 0.723 Gg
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
  resolution: 10 nm
  noise_rms: 3 nm
  sample_rate: 1 kHz
limits:
  travel_min: -5 mm
  travel_max: 5 mm
  max_force: 1000 N
  min_width: 1 ms
  max_width: 2 s
