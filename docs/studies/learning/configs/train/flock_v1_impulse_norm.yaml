# The flock_v1 task itself (w_corr = 1: the reward xi/xi_ref - 2.5 |s_avg/v0 - 1|) with
# the two changes that made PPO learn a restoring force on its drift term alone
# (configs/train/flock_v1_impulse_drift_norm.yaml): both sizes weigh alike in the batch
# (38 flocks of 27 beside the 64x4x4 box) and standardised policy inputs (obs_norm:
# snapshots). Impulse credit: its score-function gradient matches the team objective's
# finite differences (python -m agents.credit_diagnostics --only gradient).
#   flockenv train docs/studies/learning/configs/train/flock_v1_impulse_norm.yaml output=runs/train/v1_imp_norm_s0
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
