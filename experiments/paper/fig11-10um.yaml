# Fig. 11 (10 um): P control alone vs the adaptive pulse-width scheme, on the simulated paper
# stage with its default friction scatter, pre-sliding and sensor noise.
#   single run and plot:  nanopos position --spec experiments/paper/fig11-10um.yaml --plot
#   statistics:           nanopos position --spec experiments/paper/fig11-10um.yaml \
#                            --runs 200 --controller all
kind: position
stage: paper
seed: 1000
target: 10 um
start: 0 um
controller: adaptive
p_control:
  brake: 0     # the paper's P law (no braking curve; 0.6 of the force limit), as in Fig. 11
output:
  dir: data/runs
  plot: true
