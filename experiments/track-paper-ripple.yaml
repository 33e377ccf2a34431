# The closed loop of `diagnose`: a motion record of the paper's stage with a friction ripple
# the model does not declare (experiments/stages/paper-ripple.yaml).  Diagnose it, then
# position with the augmented model (README, "Diagnosis").  The paper stage is slow (F_c / c
# = 157 um/s), so the plateaus are 0.1-0.4 mm/s over 8 mm of its 10 mm travel; 200 Hz is
# plenty for a ripple of 1 mm period at these speeds.
kind: track
stage: paper-ripple
seed: 0
excitation:
  start: -4 mm
  span: 8 mm
  speeds: [0.1 mm/s, 0.2 mm/s, 0.4 mm/s]
  acceleration: 0.5 mm/s^2
  dwell: 500 ms
rate: 200 Hz
kp: 20 /s
kv: 2e6 N s/m
output:
  dir: data/runs
