# Friction identification on the simulated paper stage (the paper's section 2.2, Fig. 3):
# at each position a force ramp until breakaway (static friction), then constant-voltage steps
# from fast to slow in both directions (Coulomb, viscous, Stribeck if present).
# nanopos identify --spec experiments/identify.yaml   (or: nanopos identify)
kind: identify
stage: paper
backend: sim
seed: 0
positions: 10            # along position_span of the travel (the paper used 10)
position_span: 0.6
speeds: 14               # log-spaced, so denser at low speed
speed_min: auto          # speed_max / 75 (2 um/s on the paper stage)
speed_max: auto          # 0.95 F_c / c, within a fifth of the travel (150 um/s)
step_time: auto          # per voltage step, 6.4 M / (c + c_emf) (2.5 s); the last
                         # average_fraction is averaged
average_fraction: 0.4
steady_tol: 0.05         # reject a step whose speed still changes by more than 5 %
ramp_rate: 20 N/s        # breakaway ramp
ramp_max_force: 0.6 limit  # of the force limit (600 N on the paper stage)
motion_tol: 3 resolution  # motion that counts as breakaway (30 nm on the paper stage)
stribeck: auto           # auto: kept only if it lowers AICc; on; off
output:
  dir: data/runs
  formats: [csv, parquet]
  plot: false
