# The flock_v1 task (w_corr = 1) under the team reward, with the inputs and size mix of
# docs/studies/learning/configs/train/flock_v1_impulse_norm.yaml and one change: exploration shared by a flock
# (gSDE, one noise matrix W per flock and rollout, agents.ctde). Every bird of a flock
# then explores the same perturbation of the law for 64 decisions (6.4 time units), so
# the team reward sees it at O(1) instead of each bird's independent noise at O(1/N):
# the per-flock perturbations of a law search (CMA-ES), inside PPO.
#   flockenv train docs/studies/learning/configs/train/flock_v1_flock_explore.yaml output=runs/train/v1_flockx_s0
#   ... init_policy=runs/train/v1_impd_norm_1e8_s0 output=runs/train/v1_flockx_init_s0
#       (started from the 1e8-step drift-term policy; its log_std starts fresh)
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
  credit: team              # every bird gets the flock's reward
ppo:
  learning_rate: 3.0e-5
  n_steps: 64               # x 2050 birds = 131 200 agent-steps per rollout
  batch_size: 16400         # 131 200 / 8 minibatches
  n_epochs: 4
  gamma: 0.99
  gae_lambda: 0.95
  clip_range: 0.2
  ent_coef: 0.0
  use_sde: true              # gSDE: noise latent(obs) @ W, W drawn at each rollout's start
  sde_sample_freq: -1
  policy_kwargs:
    net_arch: [64, 64]
    log_std_init: -2.3        # gSDE std per latent unit: action noise ~0.5 with 64 latents
obs_norm: snapshots
exploration: flock          # the change: one W per flock, shared by its birds
action_scale: 0.002         # = 0.02 v0: difference.yaml's 0.02 at v0 = 1
actor_features: [nbr_speed, speed_diff, alignment, nbr_count]
critic_features: [mean_speed, polarization]
torch_threads: 1
numba_threads: 1
checkpoint_every: 2.0e6
output: runs/train/flock_v1_flock_explore
