# CMA-ES search of a degree-4 polynomial speed law (agents/search_law.py) on PPO's task
# (configs/train/default.yaml: same env without features, same sizes).
# Budget: 70 generations x 66 episodes (10 candidates + the incumbent, 3 sizes x 2).
family: poly
degree: 4               # f = sum_k c_k v (v0^2 - v^2)^k / v0^(2k), k = 1..4
seed: 0
sizes: [3, 4, [32, 4, 4]]  # N = 27, 64 punish group-speed drift; the elongated N = 512
                        # (L = 32) separates marginal from linear g = 0.1 by xi/L (README)
seeds_per_size: 2       # episodes per size per candidate (shared by a generation)
env:                    # = configs/train/default.yaml's env without features (tested)
  T: 0.01
  dt: 0.01
  substeps: 10
  max_cycles: 500       # 50 time units per episode
  corr_every: 10        # xi every 1 time unit
  features: []
  warm_start: marginal
  warm_start_lam: 0.1
  warm_start_time: 100.0
  n_snapshots: 8
  a_max: 0.5
cma:
  generations: 70
  popsize: 10
  sigma0: 0.5           # raw coefficients from x0 = 0 (no control)
  x0: null
final_seeds_per_size: 16
references: ["baseline:zero", "baseline:marginal:lam=0.1", "baseline:linear:g=0.1",
             "baseline:linear:g=0.01"]
workers: 2
threads_per_worker: 1
output: runs/search/default
checkpoint_every: 1
