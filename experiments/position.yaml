# Closed-loop positioning on the simulated paper stage: P control until the stage rests,
# then adaptive pulse width (physics.md 4) until the averaged reading is within tolerance.
# nanopos position --spec experiments/position.yaml   (or: nanopos position --target 10um)
# Quantities are given relative to the stage profile (config/relative.py) or "auto" (derived
# from it, config/derived.py), so this spec runs on every profile; the comments give the
# values on the paper stage, and the run records the resolved ones (spec.resolved.json).
kind: position
stage: paper
backend: sim
seed: 0
target: 10 um
start: 0 um
controller: adaptive      # adaptive | p | fixed-pulse
runs: 1                   # > 1: Monte Carlo over seeds seed .. seed+runs-1
tolerance: 1 resolution   # one sensor step (10 nm); the stop test adds the reading's uncertainty
p_threshold: auto         # P control first when the error is larger: eq. (2)'s reach at half
                          # the longest pulse (2.97 um)
max_pulses: 30
max_time: 300 s
average_samples: 50       # sensor samples averaged for each reading
settle_window: 1 tau      # rest: the mean position moves less than settle_tol over this (1 s)
settle_tol: 0.4 resolution  # (4 nm)
p_settle_window: 0.5 tau  # rest at the end of the P phase (0.5 s)
p_settle_tol: 1 resolution
p_control:
  gain: auto              # F_s / (0.9 p_threshold), stable at the rate (1.03e8 N/m)
  max_force: auto         # the force limit with the braking curve (1000 N), else 0.6 of it
  rate: auto              # 200 Hz, faster where the gain needs it
  brake: auto             # braking curve: 0.8 (F_max + F_c) / M (1.27e-3 m/s^2); 0: the paper's P
  brake_gain: auto        # M / 20 ms (3.6e7 N s/m)
  brake_standoff: auto    # it stops 0.3 p_threshold before the target (0.89 um)
  timeout: 60 s
adaptive:
  amplitude: 1.25 Fs      # (342.5 N)
  # b0: 2.97e-4 m/s^2     # preset b; default: eq. (2) from the stage profile
  b_floor_fraction: 0.02
  per_direction: true
  forgetting: 0.8
  dead_zone: 0.5 resolution   # moves smaller than this do not adapt b (5 nm)
  min_width: auto         # eq. (2)'s width for 0.12 sensor step (2.0 ms)
  max_width: auto         # 0.26755 M / c (200 ms)
output:
  dir: data/runs
  formats: [csv, parquet]
  plot: false             # --plot writes position.png (the paper's Fig. 11)
