# docs/studies/learning/configs/train/flock_v1_impulse_drift_balanced.yaml with one change: the policy's inputs
# standardised (obs_norm: snapshots; fixed per-column constants from the training flocks'
# warm-start states, stored in the policy). Raw, the speed column varies by ~0.1 around 1
# and the neighbour count by ~1 around 7, so a restoring force of the paper's size
# (linear g = 0.1: f' = -0.2 force per unit speed, 10 action units per unit of |v|/v0 at
# action_scale 0.002) needs first-layer weights far from their O(1) initialisation; the
# balanced run's slope stayed below 2e-4 in 3e7 steps.
#   flockenv train configs/train/flock_v1_impulse_drift_norm.yaml output=runs/train/v1_impd_norm_s0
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
  warm_start: marginal      # episodes start from thermalised flocks
  warm_start_lam: 0.01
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
obs_norm: snapshots         # the one change
action_scale: 0.002         # = 0.02 v0: difference.yaml's 0.02 at v0 = 1
actor_features: [nbr_speed, speed_diff, alignment, nbr_count]
critic_features: [mean_speed, polarization]
torch_threads: 1
numba_threads: 1
checkpoint_every: 2.0e6
output: runs/train/flock_v1_impulse_drift
