# Fig. 3: friction vs speed and its scatter over 10 positions, on the simulated paper stage.
# nanopos identify --spec experiments/paper/fig3-friction.yaml --plot
kind: identify
stage: paper
seed: 1000
positions: 10
output:
  dir: data/runs
  plot: true
