# A draft of the light nano-slide for `nanopos commission`: what a lab knows before measuring
# (mass from the drive train, sensor, travel and force limits).  Friction, pre-sliding
# and the pulse model are what commissioning measures.
# nanopos commission --draft nano-slide --stage nano-slide   (the simulated world is --stage)
name: nano-slide-commissioned
description: Light slide (0.5 kg, 0.5 mm lead) with a 1 nm sensor; a second scale for tests. Commissioned by nanopos.
mass: 0.5 kg
drive:
  resistance: 2 Ohm
  inductance: 0.2 mH
  torque_constant: 10 mNm/A
  emf_constant: 10 mV s/rad
  gear_ratio: 1
  lead: 0.5 mm
  efficiency: 0.8
  max_voltage: 12 V
sensor:
  resolution: 1 nm
  noise_rms: 0.5 nm
  sample_rate: 5 kHz
limits:
  travel_min: -5 mm
  travel_max: 5 mm
  max_force: 5 N
  min_width: 5 us
  max_width: 1 s
