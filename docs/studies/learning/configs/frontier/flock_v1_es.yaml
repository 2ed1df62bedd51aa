# PRE-REGISTRATION (committed before its run; issue #26, item 5: each learned law's point on
# the frontier). The frontier of configs/frontier/quick.yaml (the same physics, sizes, seeds,
# families, reference and statistics: flock_v1's regime, tau = 0.05, v0 = 0.1, T = 5e-4) with
# the group-level ES runs' best validated incumbents as learned markers (summary.json's
# best_x, loaded as `flockenv analyze` loads them). Each marker is one env episode per size
# and seed at substeps 1 (the law acts every physics step, as the built-in families do; the
# ES learned it at 10 physics steps per decision).
# Statistic (the frontier's own, fixed in quick.yaml): drift <s>/v0 - 1 at N = 27 against
# xi/xi_ref in 64x4x4, and each learned law against each family at its own xi_ratio
# (frontier.md's "learned" rows: the family's drift interpolated there, difference in SE).
# Reported whatever it says. poly seed 1 is left out: its law runs away (unstable in 256 of
# 256 runs of the final evaluation) and has no stationary point.
# AMENDED 2026-12-25, before the added markers ran: three markers appended (indices 5-7,
# so the first five markers' episodes are unchanged): poly_stable seed 2 and actor seed 0
# (finished after this config's first run) and actor seed 1 (run once it has finished:
# its final incumbent). The actor acts every 10 physics steps, as it was trained and as
# the final evaluation scores it: a controller's own env arguments (substeps, features)
# go on top of `env` (agents.frontier.config.learned_env). Physics, sizes, seeds,
# families and statistic unchanged.
# Run: flockenv frontier docs/studies/learning/configs/frontier/flock_v1_es.yaml --workers 2
name: frontier-flock-v1-es
out: docs/studies/learning/figures/es_v1_frontier
store: runs/frontier/flock_v1_es_store   # the family sweep (resumable; not committed)
sim:
  J: 1.0
  r_c: 1.2                  # 6 lattice neighbours
  v0: 0.1
  T: 5.0e-4                 # tau = T / v0^2 = 0.05
  dt: 0.01
  init: lattice
run:
  sample_every: 100         # one s and xi sample per time unit
  corr_every: 10000         # stored C(r) curves every 100 time units
  checkpoint_every: 20000
  dr: 0.25
  corr_method: exact
sizes:
  - {box: [3, 3, 3], steps: 200000, thermalize: 100000}   # N_min: drift and Var(s)
  - {box: [64, 4, 4], steps: 50000, thermalize: 10000, sample_every: 500}  # L_max: xi / xi_ref
seeds: [0, 1, 2]
families:
  linear: [1.0e-3, 3.0e-3, 1.0e-2, 3.0e-2, 0.1, 0.3, 1.0]
  quartic: [1.0e-2, 0.1, 1.0]
  marginal: [1.0e-4, 1.0e-3, 1.0e-2, 0.1, 1.0]
learned:
  - {spec: runs/es/flock_v1_poly_s0, label: ES poly s0}
  - {spec: runs/es/flock_v1_poly_stable_s0, label: ES poly_stable s0}
  - {spec: runs/es/flock_v1_poly_stable_s1, label: ES poly_stable s1}
  - {spec: runs/es/flock_v1_mlp_s0, label: ES mlp s0}
  - {spec: runs/es/flock_v1_mlp_s1, label: ES mlp s1}
  - {spec: runs/es/flock_v1_poly_stable_s2, label: ES poly_stable s2}
  - {spec: runs/es/flock_v1_actor_s0, label: ES actor s0}
  - {spec: runs/es/flock_v1_actor_s1, label: ES actor s1}
env:
  substeps: 1               # a law acts every physics step, like the built-in families
reference:
  kind: theory              # xi_ref: eq. (17) on the massless lattice field of 64x4x4
  g: 1.0e-4                 # reference.kind=simulated: a linear g = 1e-4 run instead (+3 runs)
stats:
  batches: 10
  stationarity_sigmas: 3.0
dominance:
  sigmas: 2.0
  grid: 201
workers: 2
threads_per_worker: 1
