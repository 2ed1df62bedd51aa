# Issue #24's check: the 64x4x4 rows of configs/eval/flock_v1.yaml (linear g = 0.1, marginal
# lam = 0.01, seeds 40-44) rerun with an empty snapshot cache by the present code (ziggurat
# noise, code-keyed snapshots), against docs/studies/flock_v1_evaluation/figures/eval_v1/ (computed before the noise change).
#   FLOCKENV_CACHE=$(mktemp -d) flockenv evaluate docs/studies/flock_v1_evaluation/configs/eval/flock_v1_fresh.yaml
cache_dir: null
controllers:
- g: 0.1
  name: linear
- lam: 0.01
  name: marginal
env:
  corr_method: exact
  features: []
episode:
  max_steps: 200000
  min_steps: 20000
  particle_steps: 20500000.0
output: docs/studies/flock_v1_evaluation/figures/eval_v1_fresh
reference: marginal lam=0.01
seeds:
- 40
- 41
- 42
- 43
- 44
sizes:
- box:
  - 64
  - 4
  - 4
  seeds:
  - 40
  - 41
  - 42
  - 43
  - 44
task: flock_v1
thermalize:
  marginal_time: 200.0
  max_particle_steps: 30000000.0
  min_time: 100.0
  relax_factor: 3.0
threads_per_worker: 1
workers: 1
