# docs/studies/learning/configs/train/flock_v1_difference.yaml with impulse credit (env.credit: impulse): the
# correlation part of each bird's reward is difference credit's (removal), the drift part is
# charged against the flock without the bird's own control impulse J_i = sum_t f_i h
# (flockenv/env/rewards.py, impulse_drift_credit). Why: alignment conserves the summed
# velocity, so a bird's speed kick leaves its own offset within ~0.5 time units while 93 % of
# it is still in N x the group speed after 1 time unit (paired runs on flock_v1 flocks); the
# removal counterfactual, a function of the current state, credits the bird for almost none
# of it. Same budget and settings as the difference run.
#   flockenv train docs/studies/learning/configs/train/flock_v1_impulse.yaml seed=S output=runs/train/v1_imp_sS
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
  credit: impulse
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
output: runs/train/flock_v1_impulse
