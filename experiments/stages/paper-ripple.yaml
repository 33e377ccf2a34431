# The paper's stage (paper.yaml) with a friction ripple nobody declared: Coulomb and static
# friction modulated by +-20 % with the screw's 1 mm lead (ball-screw drag torque varies by tens
# of percent, physics.md 6).  The controller does not know it; `nanopos diagnose` must find it
# in a motion record (experiments/track-paper-ripple.yaml), and `position --model` with the
# augmented model must do better than with the declared one (README, Diagnosis).
# DC motor, gear, elastic joint, lead screw, ball guide; laser interferometer (10 nm).
# Everything is referred to the translation axis of the slide.
#
# Unit interpretation (see physics.md section 1 and the README):
#  - mass "0.723 Gg" is the motor inertia reflected through gear and screw (G^2 J); not a typo.
#  - pre-sliding stiffnesses printed "N/m" can only be N/um (1 N then moves the slide
#    0.44 to 7.7 um); lambda F^n is in um with F in N; alpha is 1/s; c_s printed "kg/s" is
#    read as N s/mm.  beta is read as 1/um.
#  - the pre-sliding model is a reconstruction (Maxwell-slip bank plus a plastic element),
#    not the Hsieh-Pan equations, which could not be found; slide_friction (1 N) is our
#    assumption: the paper gives no value.
#  - the drive's electrical constants are not in the paper: they are chosen so that
#    G^2 J = M with a small motor (J = 1.83e-6 kg m^2) and currents of a few 100 mA.
name: paper-ripple
description: The paper stage with an undeclared +-20 % friction ripple of the screw lead (1 mm).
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
  position_periodic:
    amplitude: 0.2
    period: 1 mm
    phase: 0
