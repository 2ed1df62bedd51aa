# Baseline ranking on the flock_v1 task (`flockenv evaluate` without a config runs
# configs/eval/baselines.yaml, the flock_v0 ranking; this one is named):
#   flockenv evaluate configs/eval/flock_v1.yaml [--policy SPEC ...]
# The task's regime, sizes and weights come from the regime map and the frontier
# (README, "Correlation versus control"): tau = T/v0^2 = 0.05, the drift end N = 27 and
# the correlation end 64 x 4 x 4, reward xi/xi_ref - 2.5 |s_avg/v0 - 1| (s_avg: 50-unit
# moving average). The reference marginal lam = 0.01 is the theory's optimum of that
# reward over lam (lattice Hartree xi, marginal P(s) drift), fixed before any run.
task: flock_v1
env:
  features: []          # the controllers read only speed and ref_speed
  corr_method: exact    # all-pairs C(r) (N <= 1024)
controllers:
  - {name: linear, g: 1.0e-2}
  - {name: linear, g: 3.0e-2}
  - {name: linear, g: 1.0e-1}
  - {name: linear, g: 3.0e-1}
  - {name: linear, g: 1.0}
  - {name: marginal, lam: 3.0e-3}
  - {name: marginal, lam: 1.0e-2}
  - {name: marginal, lam: 3.0e-2}
  - {name: zero}
sizes:
  - {L: 3, seeds: [40, 41, 42, 43, 44, 45, 46, 47]}   # N = 27: the drift end (cheap)
  - {box: [64, 4, 4], seeds: [40, 41, 42, 43, 44]}    # N = 1024: the correlation end
seeds: [40, 41, 42, 43, 44]   # never used to choose anything
episode:                # env steps: clip(particle_steps / N, min_steps, max_steps)
  min_steps: 20000      # N = 1024: 200 time units (xi relaxes in ~100)
  max_steps: 200000     # N = 27: 2000 time units (its group speed relaxes slowly)
  particle_steps: 2.05e+7
thermalize:             # warm start under the controller's own built-in law
  min_time: 100.0
  marginal_time: 200.0  # the marginal group speed approaches its value as a power law
  relax_factor: 3.0     # linear: >= 3 / (2 g)
  max_particle_steps: 3.0e+7
workers: 2
threads_per_worker: 1
output: runs/eval/flock_v1
cache_dir: null
reference: marginal lam=0.01
