# Confirmation of configs/eval/flock_v1.yaml's verdict on fresh seeds (60-75), fixed before it
# ran: the reference (marginal lam = 0.01) against the best linear law of that evaluation
# (g = 0.1), 16 seeds per size (the first run's 64x4x4 seed noise of the marginal law,
# 0.089 per episode, limited it to 2.4 sigma). Reported whatever it says.
#   flockenv evaluate docs/studies/flock_v1_evaluation/configs/eval/flock_v1_confirm.yaml
task: flock_v1
env:
  features: []
  corr_method: exact
controllers:
  - {name: linear, g: 1.0e-1}
  - {name: marginal, lam: 1.0e-2}
sizes:
  - 3
  - [64, 4, 4]
seeds: [60, 61, 62, 63, 64, 65, 66, 67, 68, 69, 70, 71, 72, 73, 74, 75]
episode:
  min_steps: 20000
  max_steps: 200000
  particle_steps: 2.05e+7
thermalize:
  min_time: 100.0
  marginal_time: 200.0
  relax_factor: 3.0
  max_particle_steps: 3.0e+7
workers: 1
threads_per_worker: 1
output: runs/eval/flock_v1_confirm
cache_dir: null
reference: marginal lam=0.01
