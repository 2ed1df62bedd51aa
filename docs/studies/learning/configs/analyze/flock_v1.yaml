# Controller analysis on the flock_v1 task (flockenv analyze SPEC ... --config
# docs/studies/learning/configs/analyze/flock_v1.yaml): the env is flock_v1's (flockenv.env.config.FLOCK_V1_DEFAULTS,
# spelled out: tau = 0.05, reward xi/xi_ref - 2.5 |s_avg/v0 - 1|) with the training env's
# substeps and xi cadence (docs/studies/learning/configs/train/flock_v1_difference.yaml); the evaluation runs the
# task's two sizes on seeds no training or search used.
env:
  v0: 0.1
  T: 5.0e-4
  dt: 0.01
  a_max: 0.5
  corr_norm: reference
  drift_tau: 50.0
  drift_power: 1
  w_corr: 1.0
  w_drift: 2.5
  substeps: 10            # 0.1 time units per decision
  corr_every: 10          # xi every 1 time unit
  corr_method: exact
  features: []            # speed-only controllers; PPO brings its own
  warm_start: marginal    # every controller starts from the same marginal snapshot
  warm_start_lam: 0.01
  warm_start_time: 200.0
  n_snapshots: 1          # snapshot seed = the run's seed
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
  sizes: [3, [64, 4, 4]]  # the task's two sizes
  seeds: [100, 101]
  burn_in_time: 100.0     # time units discarded after the warm start (2 / (2 g) at g = 0.01)
  measure_time: 200.0     # time units measured
  speed_every: 10         # env steps between single-bird speed histograms
  baselines:
    - baseline:linear:g=0.1
    - baseline:marginal:lam=0.01
  hist_size: 3            # size of the plotted single-bird speed distribution
plot:
  linear_g: null          # null: restoring force matched to the first controller's
  marginal_lam: 0.01
workers: 2
threads_per_worker: 1
output: runs/analyze/flock_v1
cache_dir: null           # snapshot cache (null: $FLOCKENV_CACHE or ~/.cache/flockenv/snapshots)
