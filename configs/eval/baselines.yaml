# Baseline ranking (flockenv evaluate configs/eval/baselines.yaml): 84 runs, a few minutes
# with 2 workers on 2 idle cores; the warm starts are cached, so a rerun is faster.
env:                    # flock_v0 arguments shared by all runs (reward weights: defaults)
  T: 0.01
  dt: 0.01
  corr_every: 100       # xi every 1 time unit
  features: []          # the controllers read only speed and ref_speed
  corr_method: exact    # all-pairs C(r): 0.06 s at N = 4096 (the FFT estimator is slower here)
controllers:
  - {name: linear, g: 1.0e-3}
  - {name: linear, g: 1.0e-2}
  - {name: linear, g: 1.0e-1}
  - {name: linear, g: 1.0}
  - {name: marginal, lam: 0.1}
  - {name: quartic, g: 1.0e-1}
  - {name: zero}
sizes:                  # cubes L^3 and boxes [L1, L2, L3] (density 1); L of xi/L = longest side
  - {L: 3, seeds: [20, 21, 22, 23]}   # small flocks: cheap, and their P(s) and xi are noisy
  - {L: 4, seeds: [20, 21, 22, 23]}
  - 6
  - 8
  - 16                  # N = 4096
  - [32, 4, 4]          # elongated like real flocks (L1/L2 = 6-8): long L at modest N
  - [48, 6, 6]          # N = 1728, L = 48
seeds: [20, 21]         # independent of the seeds (0-1, 10-13) the weights were chosen on
episode:                # env steps: clip(particle_steps / N, min_steps, max_steps)
  min_steps: 3000       # N = 4096: 30 time units, 30 xi samples
  max_steps: 50000      # N <= 64: 500 time units (their P(s) is wide and slow)
  particle_steps: 1.0e+7  # N = 216: 46296 steps, 512: 19531, 1728: 5787
thermalize:             # warm start under the controller's own built-in law
  min_time: 40.0        # time units, for every controller (never cut by the cap)
  marginal_time: 80.0
  relax_factor: 3.0     # linear/quartic: >= 3 / (2 g), the uniform speed mode's relaxation
  max_particle_steps: 1.0e+7  # cap above min_time; capped cells are flagged
workers: 2
threads_per_worker: 1
output: runs/eval/baselines
cache_dir: null
reference: marginal
