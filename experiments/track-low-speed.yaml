# A low-speed excitation for the Stribeck rise: the EMPS excitation crosses low speeds only
# while accelerating, and diagnose leaves those samples out (the filtered force there is not
# described by sign(v) friction).  Plateaus from 2 to 64 mm/s over 50 mm give the speed
# dependence of friction constant-speed samples to show it on.
kind: track
stage: emps-like
seed: 0
excitation:
  start: 0 m
  span: 50 mm
  speeds: [2 mm/s, 4 mm/s, 8 mm/s, 16 mm/s, 32 mm/s, 64 mm/s]
  acceleration: 0.5 m/s^2
  dwell: 300 ms
rate: 1 kHz
kp: 160.18 /s
kv: 8557.4 N s/m
output:
  dir: data/runs
