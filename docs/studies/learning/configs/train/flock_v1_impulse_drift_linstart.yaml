# configs/train/flock_v1_impulse_drift_norm.yaml (drift term only, impulse credit, sizes
# alike, standardised inputs) continued from its 1e8-step policy with one change: the
# episodes start from snapshots thermalised under linear g = 0.1 instead of marginal
# lambda = 0.01. Marginal control holds the group speed of the long box below v0 (its
# snapshots: s/v0 = 0.86-1.00, mean 0.95), so every episode there began slow and the
# 50-unit average rewarded a positive force bias; the 1e8-step policy carries one
# (+4e-4, i.e. s/v0 ~ 1 + b / (|f'| v0) = 1.04 at its slope f' = -0.109). Linear g = 0.1
# holds s/v0 at 1.02 / 1.00 (3^3 / 64x4x4) in the evaluation.
#   flockenv train docs/studies/learning/configs/train/flock_v1_impulse_drift_linstart.yaml
task: flock_v1
seed: 0
total_timesteps: 3.0e7      # agent-steps: ~14 600 env steps (1 460 time units) per flock
sizes: [3, 3, 3, 3, 3, 3, 3, 3, 3, 3, 3, 3, 3, 3, 3, 3, 3, 3, 3, 3, 3, 3, 3, 3, 3, 3, 3, 3, 3, 3, 3, 3, 3, 3, 3, 3, 3, 3, [64, 4, 4]]
env:
  substeps: 10              # one decision every 0.1 time units
  max_cycles: 500           # 50 time units per episode
  corr_every: 10            # xi every time unit
  corr_method: exact
  features: [nbr_speed, speed_diff, alignment, nbr_count, mean_speed, polarization]
  warm_start: linear        # the change: snapshots thermalised under linear g = 0.1
  warm_start_g: 0.1
  warm_start_time: 200.0
  n_snapshots: 8
  credit: impulse
  w_corr: 0.0               # the ablation: drift term only
ppo:
  learning_rate: 3.0e-5
  n_steps: 64               # x 2050 birds = 131 200 agent-steps per rollout
  batch_size: 16400         # 131 200 / 8 minibatches
  n_epochs: 4
  gamma: 0.99
  gae_lambda: 0.95
  clip_range: 0.2
  ent_coef: 0.0
  policy_kwargs:
    net_arch: [64, 64]
    log_std_init: -0.7
obs_norm: snapshots
action_scale: 0.002         # = 0.02 v0: difference.yaml's 0.02 at v0 = 1
actor_features: [nbr_speed, speed_diff, alignment, nbr_count]
critic_features: [mean_speed, polarization]
torch_threads: 1
numba_threads: 1
checkpoint_every: 2.0e6
output: runs/train/flock_v1_impulse_drift_linstart
init_policy: runs/train/v1_impd_norm_1e8_s0   # the 1e8-step drift-term policy
