# flockenv reproduce fig3|fig4 --scale medium : <= 2 h on 2 cores with 2 workers (estimated
# 1.3e10 particle-steps at ~3-5 M particle-steps/s). Same physics as quick.yaml (see its
# header for the choice of J, T, v0, lam); larger boxes (L up to 16, N = 4096), 3 seeds,
# 1000 time units per run, and 10^4 time units (10 relaxation times at g = 1e-3) for the
# small-N linear group speed.
name: paper-medium
store: runs/paper/medium
base:
  sim: {J: 1.0, r_c: 1.2, v0: 0.1, T: 5.0e-4, dt: 0.01, init: lattice}
  run:
    steps: 100000         # 1000 time units
    thermalize: 10000
    sample_every: 500
    corr_every: 5000
    checkpoint_every: 20000
    speed_max: 4.0        # histograms on [0, 4] v0 (see quick.yaml)
    speed_bins: 160
grid:
  law:
    - {control: linear, g: 1.0e-3}
    - {control: linear, g: 1.0e-2}
    - {control: linear, g: 1.0e-1}
    - {control: linear, g: 1.0}
    - {control: marginal, lam: 0.1}
  L: [3, 4, 6, 8, 12, 16]
  seed: [0, 1, 2]
blocks:
  - set: {steps: 1000000, thermalize: 100000, sample_every: 1000, corr_every: 10000,
          checkpoint_every: 100000}
    grid:
      law:
        - {control: linear, g: 1.0e-3}
        - {control: linear, g: 1.0e-2}
      L: [3, 4, 6, 8]
      seed: [0, 1]
analysis:
  lam: 0.1
  gs: [1.0e-3, 1.0e-2, 1.0e-1, 1.0]
  fig4_L: [4, 8, 16]
  n_blocks: 10
  xi_min_L: 4
  time_window: 50.0
