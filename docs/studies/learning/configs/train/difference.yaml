# configs/train/default.yaml with difference credit: every bird is rewarded with
# N D_i = N [G(z) - G(z_-i)] (G: the env's default team reward, w_corr = 1, w_drift = 3;
# z_-i: the flock without bird i; flockenv/env/rewards.py). Everything else as default.yaml.
# PPO with one shared MLP policy for every bird of three flocks (N = 27, 64, 512) trained
# together. About 15 min on this
# 2-core machine (flockenv train configs/train/default.yaml).
seed: 0
total_timesteps: 3.0e7      # agent-steps: ~50 000 env steps (5 000 time units) per flock
sizes: [3, 4, [32, 4, 4]]   # N = 27, 64 and the elongated 512 (L = 32); evaluation: others
env:                        # the same env as configs/search/default.yaml
  T: 0.01
  dt: 0.01
  substeps: 10              # one decision every 0.1 time units
  max_cycles: 500           # 50 time units per episode
  corr_every: 10            # xi every time unit
  a_max: 0.5                # |force| cap: the paper's laws need < 0.2 at |v - v0| < 0.5 v0
  features: [nbr_speed, speed_diff, alignment, nbr_count, mean_speed, polarization]
  warm_start: marginal      # episodes start from states thermalised under marginal control
  warm_start_lam: 0.1
  warm_start_time: 100.0
  n_snapshots: 8
  credit: difference        # the only change to default.yaml (with output:)
ppo:
  learning_rate: 3.0e-5     # 1e-4 random-walked the output bias to -0.006 in 2.5e6 steps
  n_steps: 64               # x 603 birds = 38 592 agent-steps per rollout
  batch_size: 4824          # 38 592 / 8 minibatches
  n_epochs: 4
  gamma: 0.99               # horizon ~100 decisions = 10 time units
  gae_lambda: 0.95
  clip_range: 0.2
  ent_coef: 0.0
  policy_kwargs:
    net_arch: [64, 64]
    log_std_init: -0.7      # exploration std 0.5 actions = 0.01 force units
action_scale: 0.02          # force = 0.02 x action: the policy's O(1) outputs span the
                            # paper's forces (marginal lam=0.1 at |v-v0|=0.2 v0: 0.056)
actor_features: [nbr_speed, speed_diff, alignment, nbr_count]  # the deployed controller is
                            # local (plus speed, ref_speed: always seen)
critic_features: [mean_speed, polarization]  # centralised critic of the global state only
                            # (agents/ctde.py: why not the local features)
torch_threads: 1
numba_threads: 1            # small flocks: one physics thread (see agents/train_ppo.py)
checkpoint_every: 2.0e6
output: runs/train/difference
