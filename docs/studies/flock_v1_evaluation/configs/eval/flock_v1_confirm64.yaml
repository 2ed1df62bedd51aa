# Second confirmation of configs/eval/flock_v1.yaml's verdict, fixed (and committed) before it
# ran, on 64 fresh seeds per size (200-263; never used before). The test: the reference
# (marginal lam = 0.01) against the best linear law of the first evaluation (g = 0.1), the
# same task, sizes and episodes as docs/studies/flock_v1_evaluation/configs/eval/flock_v1_confirm.yaml. That run measured
# +0.035 +- 0.013 (16 seeds per size); the seed noise of the difference scales as
# 1/sqrt(seeds), so 64 seeds give a standard error near 0.0064 and the target of the frontier
# work (marginal ahead of the best linear law by >= 5 sigma) is met only if the margin holds
# at >= 0.032. The verdict is reported whatever it says; this run is not pooled with
# the earlier ones (their seeds chose the comparison).
#   flockenv evaluate docs/studies/flock_v1_evaluation/configs/eval/flock_v1_confirm64.yaml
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
seeds: [200, 201, 202, 203, 204, 205, 206, 207, 208, 209, 210, 211, 212, 213, 214, 215, 216, 217, 218, 219, 220, 221, 222, 223, 224, 225, 226, 227, 228, 229, 230, 231, 232, 233, 234, 235, 236, 237, 238, 239, 240, 241, 242, 243, 244, 245, 246, 247, 248, 249, 250, 251, 252, 253, 254, 255, 256, 257, 258, 259, 260, 261, 262, 263]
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
output: runs/eval/flock_v1_confirm64
cache_dir: null
reference: marginal lam=0.01
