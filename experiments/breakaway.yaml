# Slide-hold-slide breakaway tests: the breakaway force against the dwell at rest and against
# the previous slide's direction (nanopos breakaway; README "breakaway").
kind: breakaway
stage: paper
backend: sim
seed: 0
dwells: [0.5 s, 1 s, 2 s, 5 s, 10 s, 20 s, 50 s]   # counted from the slide's stop
previous: [same, opposite]      # the slide before the dwell: the ramp's way, or against it
directions: both
repeats: 2                      # 7 dwells x 2 x 2 x 2 = 56 trials, in a random order
slide_amplitude: 1.25 Fs
slide_width: 50 ms
coast: 300 ms                   # no drive after the slide; the stop is found in the readings
ramp_rate: 500 N/s              # the contact ages during the ramp too
ramp_max_force: 0.6 limit
motion_tol: 3 resolution        # breakaway: the reading moves this far within 10 ms
ramp_stop: 0.5 um               # the ramp ends once the stage has slid this far
order: random
output:
  dir: data/runs
  formats: [csv, parquet]
  plot: false
