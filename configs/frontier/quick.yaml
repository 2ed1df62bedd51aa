# flockenv frontier configs/frontier/quick.yaml --workers 2 : correlation against control of
# the linear, quartic and marginal law families on a 2-core machine. Units: lengths in
# lattice spacings (density 1), time in 1/J, speeds in v0.
#
# Regime: tau = T / v0^2 = 0.05 realised as v0 = 0.1, T = 5e-4 (weak rewiring: the velocity
# statistics of v0 = 1, T = 0.05 with birds moving 10x less relative to each other, so the
# neighbour count stays near 6). In this regime the laws separate: in short single-seed
# checks, xi/L in 64x4x4 and <s>/v0 at N = 27 were 0.020/0.033/0.040/0.048 and
# 0.982/1.004/1.103/1.320 for marginal lam = 0.1/0.01/1e-3/1e-4, and 0.021/0.035/0.039 and
# 1.017/1.160/1.426 for linear g = 0.1/0.01/3e-3.
#
# Sizes: the drift is measured at N_min = 27 (3x3x3), where a finite flock's group speed
# moves most, over 2000 time units after 1000 of thermalisation (1/(2g) = 500 at g = 1e-3:
# the smallest g are the slowest to settle; the CSV's stationary column says whether they
# did). xi is measured in the elongated 64x4x4 box (N = 1024, L_max = 64): it relaxes within
# ~100 time units, so 100 of thermalisation and 500 of production.
#
# Cost: 15 laws x 3 seeds x 2 sizes = 90 runs, 3.1e9 particle-steps. Timed single runs
# (one numba thread, on a 2-core machine loaded ~4x by other jobs): a 3x3x3 run (300k
# steps) 2-10 s, a 64x4x4 run (60k steps, xi every 5 time units) 15-53 s; a 13-run subset
# took 3.8 min on one worker, so ~25 CPU minutes in all at that load. On 2 idle cores
# expect 10-13 CPU minutes, i.e. ~6-7 minutes with --workers 2. A learned controller (env
# episodes, one Python step per physics step at substeps 1) adds ~40 s per size and seed.
name: frontier-quick
out: runs/frontier/quick
store: null                 # <out>/store (the sweep store; rerun to resume)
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
learned: []                 # law .json files or PPO run dirs, drawn as single markers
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
