# One pulse from rest on the simulated paper stage: 1.25 F_s for 200 ms.
# nanopos pulse --spec experiments/pulse.yaml   (or just: nanopos pulse)
kind: pulse
stage: paper          # or paper-macro, or a path to a profile, or an inline profile
backend: sim
seed: 0
width: auto           # the longest adaptive pulse, 0.26755 M / c (200 ms on the paper stage)
amplitude: 1.25 Fs    # or a force: 342.5 N
output:
  dir: data/runs
  formats: [csv, parquet]
