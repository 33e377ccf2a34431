# Closed-loop positioning on the simulated paper stage: P control until the stage rests,
# then adaptive pulse width (physics.md 4) until the averaged reading is within tolerance.
# nanopos position --spec experiments/position.yaml   (or: nanopos position --target 10um)
kind: position
stage: paper
backend: sim
seed: 0
target: 10 um
start: 0 um
controller: adaptive      # adaptive | p | fixed-pulse
runs: 1                   # > 1: Monte Carlo over seeds seed .. seed+runs-1
tolerance: 1 resolution    # one sensor step (10 nm on the paper stage); the stop test adds the reading's uncertainty
p_threshold: 3 um         # P control first when the error is larger than this
max_pulses: 30
max_time: 300 s
average_samples: 50       # sensor samples averaged for each reading
settle_window: 1 s        # rest: the mean position moves less than settle_tol over this
settle_tol: 4 nm
p_control:
  gain: 1e8 N/m           # stall band F_s / K_p = 2.7 um
  max_force: 0.6 limit    # of the profile's force limit (600 N on the paper stage)
  rate: 200 Hz
  timeout: 60 s
adaptive:
  amplitude: 1.25 Fs
  # b0: 2.97e-4 m/s^2     # preset b; default: eq. (2) from the stage profile
  b_floor_fraction: 0.02
  per_direction: true
  forgetting: 0.8
  dead_zone: 5 nm          # moves smaller than this do not adapt b (half a sensor step)
  min_width: 2 ms
  max_width: 200 ms
output:
  dir: data/runs
  formats: [csv, parquet]
  plot: false             # --plot writes position.png (the paper's Fig. 11)
