# Pulse-width sweep on the simulated paper stage (the paper's Fig. 10).
# nanopos sweep --spec experiments/sweep.yaml   (or: nanopos sweep)
kind: sweep
stage: paper
backend: sim
seed: 0
widths:                  # a range ...
  from: auto             # 0.001338 M / c within the limits: 1 ms on the paper stage
  to: auto               # 1.338 M / c within the limits: 1 s on the paper stage
  count: 50
  spacing: log           # log | linear
  # values: [5 ms, 10 ms, 20 ms, 200 ms]   # ... or a list
amplitude: 1.25 Fs       # or a force
repeats: 15              # n_s per width and direction
directions: both         # both | positive | negative
start_positions: 5       # spread over start_span of the travel
start_span: 0.8
fit_max_width: 200 ms    # b of eq. (2) is fitted on widths up to this
average_samples: 20
settle_window: 1 tau       # the stage's settling time (1 s on the paper stage)
settle_tol: 0.4 resolution # 4 nm on the paper stage
settle_timeout: 30 s
confidence: 0.95
output:
  dir: data/runs
  formats: [csv, parquet]
  plot: false
