# CMA-ES search of a degree-4 polynomial speed law on the flock_v1 task (the regime where the
# law families separate: tau = 0.05, the drift end N = 27 and the correlation end 64x4x4;
# reward xi/xi_ref - 2.5 |s_avg/v0 - 1|, flockenv.env.config.FLOCK_V1_DEFAULTS).
#   flockenv search-law docs/studies/learning/configs/search/flock_v1.yaml seed=0 output=runs/search/flock_v1_s0
# Budget (small: a 64x4x4 episode costs ~4 s): 12 generations x 7 candidates (6 + the
# incumbent) x 2 sizes x 1 episode of 100 time units, then 6 fresh episodes per size; about
# 10 min per seed on one core. Its law is then placed on the frontier as a learned
# controller (configs/frontier/learned_v1.yaml).
task: flock_v1
family: poly
degree: 4               # f = sum_k c_k v (v0^2 - v^2)^k / v0^(2k), k = 1..4 (marginal: k = 3)
seed: 0
sizes: [3, [64, 4, 4]]
seeds_per_size: 1
env:
  substeps: 10          # the law acts on its own speed; held for 0.1 time units
  max_cycles: 1000      # 100 time units per episode
  corr_every: 10        # xi every time unit
  features: []
  corr_method: exact
  warm_start: marginal  # episodes start from thermalised flocks (speed near v0)
  warm_start_lam: 0.01
  warm_start_time: 200.0
  n_snapshots: 4
cma:
  generations: 12
  popsize: 6
  sigma0: 0.5
  x0: null              # no control
final_seeds_per_size: 6
references: ["baseline:zero", "baseline:marginal:lam=0.01", "baseline:linear:g=0.1",
             "baseline:linear:g=0.03"]
workers: 1
threads_per_worker: 1
output: runs/search/flock_v1
checkpoint_every: 1
