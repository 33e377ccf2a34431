# The paper's slide as load-tested on its own (Fig. 6 and 7), with a gross-sliding friction of
# 1 N: loads of 0.1 to 1 N then move it 0.04 to 4 um and its creep (lambda F^n) is measurable.
# Coupled rigidly to the drive (eq. 4), a 1 N slide would spring back so much that 50 ms pulses
# end 45 % short of eq. (3), which the paper's measured Fig. 10 contradicts; the coupled
# profile paper.yaml therefore uses 0.1 N.  That tension is a limit of the reconstruction.
# The stage of "Nano-positioning using an adaptive pulse width approach":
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
name: paper-slide
description: The paper's slide as load-tested on the optical bench (Fig. 7), slide friction 1 N.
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
  slide_friction: 1 N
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
