# The paper's stage with an undeclared friction that varies along the travel with no named
# form: a random smooth factor (five Gaussian bumps of random place, width 0.4 to 1.2 mm and
# height, drawn once with numpy's default_rng(2026)), a natural cubic spline through 21
# knots.  No candidate of diagnose's catalogue has this form: it is the test world of the data-driven friction map.
name: paper-map
description: The paper stage with an undeclared smooth friction map along the travel (no named form).
mass: 0.723 Gg
friction:
  static: 274 N
  coulomb: 152 N
  viscous: 967167 N s/m
presliding:
  k1: 0.13 N/um
  k2: 2.13 N/um
  beta: 5 /um
  n: 2.81
  lambda: 0.09 um        # plastic displacement lambda*F^n, F in N
  alpha: 1 /s
  damping: 0.9 N s/mm
  slide_friction: 0.1 N
  slide_mass: 1 kg
  elements: 24
scatter:
  macro: 0.15            # up to +-15 % with position and time (paper, Fig. 3)
  micro: 0.06            # up to +-6 % in pre-sliding (paper, Fig. 7)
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
  travel_min: -5 mm      # 10 mm travel (the paper's X_sl), centred on the start
  travel_max: 5 mm
  max_force: 1000 N
  min_width: 1 ms
  max_width: 2 s
undeclared:
  friction_map:
    positions: [-5.0 mm, -4.5 mm, -4.0 mm, -3.5 mm, -3.0 mm, -2.5 mm, -2.0 mm, -1.5 mm, -1.0 mm, -0.5 mm, 0.0 mm, 0.5 mm, 1.0 mm, 1.5 mm, 2.0 mm, 2.5 mm, 3.0 mm, 3.5 mm, 4.0 mm, 4.5 mm, 5.0 mm]
    factors: [0.9616, 0.9035, 0.8229, 0.7640, 0.7754, 0.8517, 0.9337, 0.9796, 0.9996, 1.0121, 1.0194, 1.0230, 1.0253, 1.0248, 1.0199, 1.0120, 1.0002, 0.9785, 0.9608, 0.9717, 0.9914]
