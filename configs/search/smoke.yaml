# Tiny law search for tests and smoke runs (a few seconds): two small flocks, 20-step
# episodes from briefly thermalised snapshots, 4 candidates x 2 generations.
family: poly
degree: 4
seed: 0
sizes: [3, [4, 3, 3]]
seeds_per_size: 1
env:
  T: 0.01
  substeps: 10
  max_cycles: 20
  corr_every: 10
  features: []
  warm_start: marginal
  warm_start_lam: 0.1
  warm_start_time: 2.0
  n_snapshots: 2
cma:
  generations: 2
  popsize: 4
  sigma0: 0.5
final_seeds_per_size: 2
workers: 1
output: runs/search/smoke
