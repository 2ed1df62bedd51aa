# CMA-ES search of a one-hidden-layer tanh law f = v0 s (W2 . tanh(W1 (u - 1) + b1) + b2)
# (8 hidden units, 25 parameters: no shape presupposed) on the same task as default.yaml.
# Budget: 50 generations x 78 episodes (12 candidates + the incumbent, 3 sizes x 2).
family: mlp
hidden: 8
scale: 0.1              # output scale (1/time): keeps the weights of order one
seed: 0
sizes: [3, 4, [32, 4, 4]]
seeds_per_size: 2
env:
  T: 0.01
  dt: 0.01
  substeps: 10
  max_cycles: 500
  corr_every: 10
  features: []
  warm_start: marginal
  warm_start_lam: 0.1
  warm_start_time: 100.0
  n_snapshots: 8
  a_max: 0.5
cma:
  generations: 50
  popsize: 12
  sigma0: 0.5           # from x0 = 0 (f = 0, no control)
  x0: null
final_seeds_per_size: 16
references: ["baseline:zero", "baseline:marginal:lam=0.1", "baseline:linear:g=0.1",
             "baseline:linear:g=0.01"]
workers: 2
threads_per_worker: 1
output: runs/search/mlp
checkpoint_every: 1
