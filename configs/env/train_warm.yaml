# A training setup: N = 512 from a pool of 8 snapshots thermalised for 100 time units under
# marginal control (lam = 0.1), 10 physics steps per decision (0.1 time units).
env:
  L: 8
  T: 0.01
  substeps: 10
  max_cycles: 500       # 50 time units per episode
  corr_every: 10        # xi every 1 time unit
  features: [nbr_speed, speed_diff, alignment, nbr_count]
  warm_start: marginal
  warm_start_lam: 0.1
  warm_start_time: 100.0
  n_snapshots: 8
