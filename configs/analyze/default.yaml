# Controller analysis (flockenv analyze SPEC ... [--config configs/analyze/default.yaml]).
# Shape of the force law (probe + AIC/BIC fits) and an evaluation on the paper's axes at
# sizes used neither by the law search nor by PPO training (both: 3^3, 4^3, 32x4x4).
# Cost: the 3 baselines alone take ~4 CPU-min (6 min wall on a loaded 2-core machine); 3
# controllers + 3 baselines ~8 CPU-min, ~4-5 min with 2 workers on 2 idle cores (cached
# warm starts are reused by later runs).
env:                      # flock_v0 arguments (configs/train/default.yaml physics); a PPO
  T: 0.01                 # model's own features / substeps / a_max go on top of these
  dt: 0.01
  substeps: 10            # 0.1 time units per decision
  corr_every: 10          # xi every 1 time unit
  corr_method: exact
  features: []            # speed-only controllers; PPO brings its own
  warm_start: marginal    # every controller starts from the same marginal snapshot
  warm_start_lam: 0.1
  warm_start_time: 100.0
  n_snapshots: 1          # snapshot seed = the run's seed
  a_max: 0.5              # the force cap of training (configs/train/default.yaml)
probe:
  u_min: 0.5              # v / v0 range of the probe
  u_max: 1.5
  points: 201
  delta: 0.2              # Delta / v0 of asymmetry, restoring force R and marginality index
  slope_h: 0.01           # five-point derivative step at v0 (units of v0)
  noise_floor: 1.0e-6     # sigma_floor / max|f| of the fit likelihoods
  couple_speed_diff: true # speed_diff = u - typical neighbour speed
  sweep_points: 11        # values per feature in the sensitivity sweep (5-95 % range)
typical:                  # typical in-flock observations (only for controllers with features)
  L: 6
  steps: 100              # env steps (10 time units at substeps 10)
  burn_in: 20
  seed: 0
evaluation:
  sizes: [5, 7, 10, [40, 5, 5]]   # N = 125, 343, 1000, 1000 (elongated, L = 40)
  seeds: [100, 101]
  burn_in_time: 100.0     # time units discarded after the warm start (2 / (2 g) at g = 0.01)
  measure_time: 200.0     # time units measured
  speed_every: 10         # env steps between single-bird speed histograms
  baselines:
    - baseline:linear:g=0.01
    - baseline:linear:g=0.1
    - baseline:marginal:lam=0.1
  hist_size: 7            # size of the plotted single-bird speed distribution
plot:
  linear_g: null          # null: restoring force matched to the first controller's
  marginal_lam: 0.1
workers: 2
threads_per_worker: 1
output: runs/analyze
cache_dir: null           # snapshot cache (null: $FLOCKENV_CACHE or ~/.cache/flockenv/snapshots)
