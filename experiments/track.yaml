# nanopos track: follow an excitation and log the motion (time_s, position_m, force_N) for
# `nanopos diagnose --data` or `nanopos identify --data`.  This one has the shape of the EMPS
# record (data/emps): back and forth over most of the travel at three plateau speeds, given
# relative to the stage (config/relative.py), so it runs on every profile: on the EMPS-like
# stage it is the EMPS record's 0.24 m at 42, 83 and 125 mm/s with 1 m/s^2 and the EMPS
# device's loop gains (kp 160.18 /s, kv 8557 N s/m); on the paper stage, whose viscous friction
# limits it to 0.88 mm/s, 0.2 mm at 33, 65 and 99 um/s.
kind: track
stage: emps-like
seed: 0
excitation:
  start: auto                  # the span centred in the travel
  span: auto                   # 0.775 travel, or less: a pass at the slowest speed <= 6 s
  speeds: [0.03775 vtop, 0.0746 vtop, 0.1124 vtop]   # vtop: config/derived.py
  acceleration: 0.25 amax      # amax = (F_max - F_c) / M
  dwell: 300 ms
  repeats: 1
rate: 1 kHz
kp: auto                       # 0.16 rate
kv: auto                       # 0.09 M rate
output:
  dir: data/runs
