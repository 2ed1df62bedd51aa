# docs/studies/learning/configs/train/flock_v1_impulse_drift.yaml with one change: the two sizes weigh alike in
# the batch. There one flock of 27 birds trains beside one of 1024, so 97 % of the
# agent-steps -- and of PPO's gradient -- come from the long box, while the evaluation
# averages the reward over sizes. `python -m agents.credit_diagnostics --only gradient`
# measured the team objective's gradient in this training env (w_corr = 0, finite
# differences; the impulse credit's score-function estimate agrees): for a shared force
# bias it is -101 +- 25 at N = 27 (those snapshots start fast) and +158 +- 1 at 64x4x4
# (they start 10 % slow, and the 50-unit moving average of the drift term starts at the
# snapshot), while both sizes favour a restoring slope. Weighted 27:1024 by agent-steps the
# bias term wins (the learned forces of the earlier runs carry a positive bias of
# 3e-4 - 1e-3 from the first checkpoints on); 38 flocks of 27 (1026 birds) beside the long
# box weigh the sizes alike, as the evaluation does.
#   flockenv train docs/studies/learning/configs/train/flock_v1_impulse_drift_balanced.yaml output=runs/train/v1_impd_bal_s0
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
action_scale: 0.002         # = 0.02 v0: difference.yaml's 0.02 at v0 = 1
actor_features: [nbr_speed, speed_diff, alignment, nbr_count]
critic_features: [mean_speed, polarization]
torch_threads: 1
numba_threads: 1
checkpoint_every: 2.0e6
output: runs/train/flock_v1_impulse_drift
