# nanopos track: follow an excitation and log the motion (time_s, position_m, force_N) for
# `nanopos diagnose --data` or `nanopos identify --data`.  This one has the shape of the EMPS
# record (data/emps): 0 -> 0.24 m and back at three plateau speeds, on the EMPS-like stage,
# with the EMPS loop gains.
kind: track
stage: emps-like
seed: 0
excitation:
  start: 0 m
  span: 0.24 m
  speeds: [42 mm/s, 83 mm/s, 125 mm/s]
  acceleration: 1 m/s^2
  dwell: 300 ms
  repeats: 1
rate: 1 kHz
kp: 160.18 /s
kv: 8557.4 N s/m
output:
  dir: data/runs
