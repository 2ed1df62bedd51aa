# A seconds-long version of default.yaml (tests): tiny flocks and episodes.
env:
  T: 0.01
  substeps: 10
  corr_every: 5
  corr_method: exact
  features: []
  warm_start: marginal
  warm_start_lam: 0.1
  warm_start_time: 2.0
  n_snapshots: 1
probe:
  points: 101
typical:
  L: 3
  steps: 20
  burn_in: 5
  seed: 0
evaluation:
  sizes: [3, [6, 3, 3]]
  seeds: [0]
  burn_in_time: 1.0
  measure_time: 2.0
  speed_every: 2
  baselines:
    - baseline:linear:g=0.1
    - baseline:marginal:lam=0.1
  hist_size: 3
workers: 1
output: runs/analyze/smoke
