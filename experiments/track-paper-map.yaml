# The data-driven loop of `diagnose`: a motion record of the paper stage with a friction that
# varies along the travel with no named form (experiments/stages/paper-map.yaml).  Diagnose
# it (a friction map is fitted), then position with the augmented model (README, "Diagnosis").
kind: track
stage: paper-map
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
