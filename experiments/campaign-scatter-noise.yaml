# How do the adaptive law and the fixed-b baseline degrade as the friction scatter grows and
# the sensor gets noisier?  10 um moves on the paper stage, 3 x 3 conditions, 20 seeds each.
# nanopos campaign experiments/campaign-scatter-noise.yaml --plot
# (on a Dask cluster: --scheduler tcp://HOST:8786)
kind: campaign
base: position
stage: paper
spec:
  target: 10 um
design:
  kind: grid
  factors:
    stage.scatter.macro: [0.05, 0.15, 0.30]
    stage.sensor.noise_rms: [1 nm, 3 nm, 6 nm]
    spec.controller: [adaptive, fixed-pulse]
seeds: 20
seed: 1000
output:
  dir: data/runs
  plot: true
