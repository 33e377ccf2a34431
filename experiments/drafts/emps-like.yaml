# A draft of the EMPS-like ball-screw stage for `nanopos commission`: what a lab knows before measuring
# (mass from the drive train, sensor, travel and force limits).  Friction, pre-sliding
# and the pulse model are what commissioning measures.
# nanopos commission --draft emps-like --stage emps-like   (the simulated world is --stage)
name: emps-like-commissioned
description: EMPS-like ball-screw stage (95 kg, 2.5 mm lead) for diagnosis tests. Commissioned by nanopos.
mass: 95.1 kg
drive:
  resistance: 1 Ohm
  inductance: 0.5 mH
  torque_constant: 50 mNm/A
  emf_constant: 50 mV s/rad
  gear_ratio: 1
  lead: 2.5 mm
  efficiency: 1.0
  max_voltage: 48 V
sensor:
  resolution: 50 nm
  noise_rms: 0 nm
  sample_rate: 1 kHz
limits:
  travel_min: -0.01 m
  travel_max: 0.3 m
  max_force: 400 N
  min_width: 1 ms
  max_width: 2 s
