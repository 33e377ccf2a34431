# A simulated stage shaped like the EMPS rig (data/emps): about 95 kg on a ball screw of 2.5 mm
# lead, Coulomb and viscous friction as the published reference model, an encoder on a 50 nm
# grid.  Used to test `diagnose` on simulated records with undeclared effects switched on; the
# real record is in data/emps/.
name: emps-like
description: EMPS-like ball-screw stage (95 kg, 2.5 mm lead) for diagnosis tests.
mass: 95.1 kg
friction:
  static: 20.4 N
  coulomb: 20.4 N
  viscous: 203.5 N s/m
scatter:
  macro: 0
  micro: 0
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
