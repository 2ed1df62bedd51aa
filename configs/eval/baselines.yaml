# Baseline ranking (flockenv evaluate configs/eval/baselines.yaml). About 8-10 minutes
# with 2 workers on 2 cores; the warm starts are cached, so a rerun is faster.
env:                    # flock_v0 arguments shared by all runs (reward weights: defaults)
  T: 0.01
  dt: 0.01
  corr_every: 100       # xi every 1 time unit
  features: []          # the controllers read only speed and ref_speed
controllers:
  - {name: linear, g: 1.0e-3}
  - {name: linear, g: 1.0e-2}
  - {name: linear, g: 1.0e-1}
  - {name: linear, g: 1.0}
  - {name: marginal, lam: 0.1}
  - {name: quartic, g: 1.0e-1}
  - {name: zero}
sizes: [3, 4, 6, 8, 12, 16]   # N = 27 ... 4096
seeds: [0, 1]
episode:
  min_steps: 50000      # 500 time units for the small flocks (their P(s) is wide)
  max_steps: 100000
  particle_steps: 3.0e+7  # N = 4096: 7324 steps (73 time units)
thermalize:
  min_time: 50.0        # time units
  marginal_time: 100.0
  relax_factor: 3.0     # linear/quartic: >= 3 / (2 g), the uniform speed mode's relaxation
  max_particle_steps: 5.0e+7
workers: 2
threads_per_worker: 1
output: runs/eval/baselines
cache_dir: null
reference: marginal
