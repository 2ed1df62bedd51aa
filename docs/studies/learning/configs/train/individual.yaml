# Diagnostic, not the experiment: configs/train/default.yaml plus an individual speed term
# in every bird's reward (w_ind = 3: -3 ((|v_i| - v0_i) / v0_i)^2). It gives each bird credit
# for its own action, which the shared team reward does not; a restoring force learned here
# and not under the team reward locates PPO's difficulty in credit assignment.
# flockenv train docs/studies/learning/configs/train/individual.yaml   (~8 min)
seed: 0
total_timesteps: 3.0e7
sizes: [3, 4, [32, 4, 4]]
env:
  T: 0.01
  dt: 0.01
  substeps: 10
  max_cycles: 500
  corr_every: 10
  a_max: 0.5
  features: [nbr_speed, speed_diff, alignment, nbr_count, mean_speed, polarization]
  warm_start: marginal
  warm_start_lam: 0.1
  warm_start_time: 100.0
  n_snapshots: 8
  w_ind: 3.0                # the only change to the task
ppo:
  learning_rate: 3.0e-5
  n_steps: 64
  batch_size: 4824
  n_epochs: 4
  gamma: 0.99
  gae_lambda: 0.95
  clip_range: 0.2
  ent_coef: 0.0
  policy_kwargs:
    net_arch: [64, 64]
    log_std_init: -0.7
action_scale: 0.02
actor_features: [nbr_speed, speed_diff, alignment, nbr_count]
critic_features: null       # the individual term depends on the bird's own speed: the critic
                            # sees every column
torch_threads: 1
numba_threads: 1
checkpoint_every: 2.0e6
output: runs/train/individual
