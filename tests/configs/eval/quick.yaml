# A seconds-long smoke version of baselines.yaml (tests and CI): same controllers, tiny runs.
env:
  T: 0.01
  corr_every: 20
  features: []
controllers:
  - {name: linear, g: 1.0e-3}
  - {name: linear, g: 1.0e-2}
  - {name: linear, g: 1.0e-1}
  - {name: linear, g: 1.0}
  - {name: marginal, lam: 0.1}
  - {name: quartic, g: 1.0e-1}
  - {name: zero}
sizes: [3, [6, 3, 3]]
seeds: [0]
episode:
  min_steps: 400
  max_steps: 400
  particle_steps: 1.0e+4
thermalize:
  min_time: 2.0
  marginal_time: 2.0
  relax_factor: 0.0
  max_particle_steps: 2.0e+4
workers: 1
output: runs/eval/quick
