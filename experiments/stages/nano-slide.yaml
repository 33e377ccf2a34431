# A light stage of another scale than the paper's: a 0.5 kg slide (with the reflected inertia
# of a small coreless micromotor) on a 0.5 mm lead screw and a crossed-roller guide, read by a
# nanometre interferometer.  Not a measured stage: its numbers are chosen to be physically
# consistent and far from the paper stage's (mass 1.4 million times smaller, friction 270 times
# smaller, sensor 10 times finer), so that every command is exercised at another scale.
name: nano-slide
description: Light slide (0.5 kg, 0.5 mm lead) with a 1 nm sensor; a second scale for tests.
mass: 0.5 kg
friction:
  static: 1.0 N
  coulomb: 0.7 N
  viscous: 60 N s/m           # M / c = 8.3 ms
presliding:
  k1: 0.01 N/um
  k2: 0.5 N/um
  beta: 50 /um
  n: 2.0
  lambda: 0.02 um             # plastic displacement lambda*F^n, F in N
  alpha: 10 /s                # creep time constant 0.1 s
  damping: 0.05 N s/mm        # the contact rings at 160 Hz, damping ratio 0.05
  slide_friction: 0.005 N     # elastic range about 10 nm, as the paper stage's 4 sensor steps
  slide_mass: 0.1 kg
  elements: 24
scatter:
  macro: 0.05
  micro: 0.03
drive:
  resistance: 2 Ohm
  inductance: 0.2 mH
  torque_constant: 10 mNm/A   # 100 N/A through the screw; back-EMF damping 6300 N s/m
  emf_constant: 10 mV s/rad   # when the drive is voltage-controlled (identification)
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
