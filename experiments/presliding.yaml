# Static load tests of the slide (the paper's Fig. 6 and 7): weights on the slide in small
# increments up to breakaway, unloading from several levels, creep under constant loads, and a
# release test for the damping.
# nanopos presliding --spec experiments/presliding.yaml   (or: nanopos presliding)
kind: presliding
stage: paper
backend: sim
seed: 0
load_source: weights     # weights (operator or simulated slide) | motor (real stages whose
                         # drive passes a sub-breakaway force to the slide)
load_step: 4 mN          # at least 10 steps to breakaway
max_load: 5 N
step_wait: 3 s           # nanometre motion goes on: wait at each load
unload_levels: [0.3, 0.6, 0.9]    # fractions of the breakaway load
creep_levels: [0.4, 0.6, 0.8]
creep_time: 10 s
release_level: 0.2
output:
  dir: data/runs
  formats: [csv, parquet]
  plot: false
