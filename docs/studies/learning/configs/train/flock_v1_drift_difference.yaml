# Ablation of docs/studies/learning/configs/train/flock_v1_difference.yaml: the same PPO run with the correlation
# term switched off (env.w_corr = 0), so every bird is rewarded with the drift part of N D_i
# only. Why: on thermalised flock_v1 flocks the correlation part of N D_i varies across birds
# with a standard deviation of 5.6 (N = 27) and 2.1 (64x4x4) against 0.16 and 0.29 for the
# drift part; if PPO learns a restoring force without it, that noise is what blocks learning
# under the full reward. (The optimum of this reward is the stiffest law that keeps s = v0.)
# Original header:
# PPO with difference credit on the flock_v1 task (flockenv.env.config.FLOCK_V1_DEFAULTS:
# tau = 0.05, reward xi/xi_ref - 2.5 |s_avg/v0 - 1|), trained on its two sizes together: the
# drift end N = 27 and the correlation end 64x4x4. Everything else as docs/studies/learning/configs/train/difference.yaml
# (same budget), with the force scale moved with v0 = 0.1 (forces scale with v0).
#   flockenv train docs/studies/learning/configs/train/flock_v1_drift_difference.yaml seed=S output=runs/train/v1_drift_sS
task: flock_v1
seed: 0
total_timesteps: 3.0e7      # agent-steps: ~28 500 env steps (2 850 time units) per flock
sizes: [3, [64, 4, 4]]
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
  credit: difference
  w_corr: 0.0               # the ablation: drift term only
ppo:
  learning_rate: 3.0e-5
  n_steps: 64               # x 1051 birds = 67 264 agent-steps per rollout
  batch_size: 8408          # 67 264 / 8 minibatches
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
output: runs/train/flock_v1_drift_difference
