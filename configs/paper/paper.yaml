# flockenv reproduce fig3|fig4 --scale paper : the paper's own sizes and run lengths, for a
# cluster (flockenv reproduce fig3 --scale paper --backend ray --address auto; the store
# must be on a file system every node sees). Methods: density 1, r_c = 1.2, lattice start,
# 2e4 thermalisation + 1.2e6 production steps sampled every 1000, dt = 0.01 (marginal) and
# 0.001 (linear), N up to ~3e5 (L = 66). J, T, v0, lam as in quick.yaml (the SI values are
# unknown). benchmarks/bench_sweep.py prints the projected cost (~1e13 particle-steps).
name: paper-full
store: runs/paper/paper
base:
  sim: {J: 1.0, r_c: 1.2, v0: 0.1, T: 5.0e-4, init: lattice}
  run:
    steps: 1200000
    thermalize: 20000
    sample_every: 1000
    corr_every: 10000
    checkpoint_every: 100000
    speed_max: 4.0        # histograms on [0, 4] v0 (see quick.yaml)
    speed_bins: 160
grid:
  law:
    - {control: linear, g: 1.0e-3, dt: 0.001}
    - {control: linear, g: 1.0e-2, dt: 0.001}
    - {control: linear, g: 1.0e-1, dt: 0.001}
    - {control: linear, g: 1.0, dt: 0.001}
    - {control: marginal, lam: 0.1, dt: 0.01}
  L: [3, 4, 6, 8, 12, 16, 24, 32, 48, 66]
  seed: [0, 1, 2]
analysis:
  lam: 0.1
  gs: [1.0e-3, 1.0e-2, 1.0e-1, 1.0]
  fig4_L: [4, 16, 66]
  n_blocks: 10
  xi_min_L: 4
  time_window: 100.0
