# Seconds-long smoke run (tests): two tiny flocks of different sizes.
seed: 0
total_timesteps: 1260       # two rollouts of 10 steps x 63 birds
sizes: [3, [4, 3, 3]]       # N = 27 and 36
env:
  T: 0.01
  substeps: 2
  max_cycles: 10
  corr_every: 5
  a_max: 0.5
  features: [nbr_speed, speed_diff, alignment, nbr_count]
ppo:
  n_steps: 10
  batch_size: 126
  n_epochs: 1
  policy_kwargs: {net_arch: [8], log_std_init: -3.0}
checkpoint_every: 630
output: runs/train/smoke
