# Fig. 10: displacement vs pulse width at 1.25 F_s, n_s = 15 per width and direction, on the
# simulated paper stage (friction scatter, pre-sliding, sensor noise).  The widths include
# 200 ms, where the paper reads "about 10 um".
# nanopos sweep --spec experiments/paper/fig10-sweep.yaml --plot
# (--stage paper-macro for the pure macro model of eqs. 1 and 3)
kind: sweep
stage: paper
seed: 1000
widths:
  values: [1 ms, 2 ms, 3 ms, 5 ms, 7 ms, 10 ms, 15 ms, 20 ms, 30 ms, 40 ms, 50 ms, 70 ms,
           100 ms, 150 ms, 200 ms, 300 ms, 500 ms, 700 ms, 1000 ms]
amplitude: 1.25 Fs
repeats: 15
output:
  dir: data/runs
  plot: true
