# flockenv reproduce fig3|fig4 --scale quick : the paper's Figs. 3 and 4 on a 2-core laptop
# (<= 15 min with 2 workers). Units: lengths in lattice spacings (density 1, N = L^3), time in
# 1/J, speeds in units of v0.
#
# Parameters (the paper's SI Table S2 is not available; chosen here and documented):
#   J = 1, r_c = 1.2 (6 lattice neighbours), dt = 0.01 (the paper's marginal step; the linear
#   force 2 g (v0 - |v|) is weak for every g here, so the same step is stable for linear).
#   v0 = 0.1, T = 5e-4: the weak-rewiring regime. Velocity dynamics is invariant under
#   v -> a v, v0 -> a v0, T -> a^2 T, so this has the velocity statistics of v0 = 1,
#   T = 0.05 (polarization ~0.987, inside the paper's 0.95-0.99), while birds move 10x
#   less relative to each other and the neighbour count stays near 6 (the paper's
#   "sharply peaked at n_c = 6"). Time scales 1/(2g), 1/J are unchanged by the rescaling.
#   Marginal lam = 0.01, chosen from the regime map (python -m flockenv.paper.regime; window of
#   flockenv.paper.regime.marginal_window for cubes L <= 12 at tau = 0.05, N_min = 27):
#   marginal control can be both scale-free (xi/xi_ref >= 0.95 at L = 12) and speed-flat
#   (|drift| <= 2 % at N = 27) for lam in [0.0046, 0.031]; 0.01 is near its geometric middle.
#   (The earlier choice, lam = 0.1, lies above the window: too stiff to stay scale-free at
#   L = 12.) tau = 0.05 is kept because there linear control's window is shut for every
#   L >= 8 (eq. 10 made quantitative): the reproduction's contrast.
#
# Run lengths: 300 time units per run for the xi panels (xi of these sizes relaxes within
# ~100), and 5000 time units (= 5 relaxation times 1/(2g) at g = 1e-3) at N = 27, 64, 216
# for the linear group speed of panel b. At L >= 8 the g = 1e-3 group speed is NOT
# stationary in 300 time units (it starts at v0 and relaxes in 500): the CSV's
# s_first_half / s_second_half and relax_times columns say so.
name: paper-quick
store: runs/paper/quick
base:
  sim:
    J: 1.0
    r_c: 1.2
    v0: 0.1
    T: 5.0e-4
    dt: 0.01
    init: lattice
  run:
    steps: 30000          # 300 time units of production
    thermalize: 5000      # 50 time units
    sample_every: 500     # one xi / s sample every 5 time units
    corr_every: 5000      # C(r) and speed histograms every 50 time units
    checkpoint_every: 10000
    speed_max: 4.0        # single-bird histograms on [0, 4] v0: linear g = 1e-3 at N = 27
    speed_bins: 160       # cruises near 2 v0, and birds beyond the top edge would be lost
grid:
  law:
    - {control: linear, g: 1.0e-3}
    - {control: linear, g: 1.0e-2}
    - {control: linear, g: 1.0e-1}
    - {control: linear, g: 1.0}
    - {control: marginal, lam: 0.01}
  L: [3, 4, 6, 8, 10, 12]
  seed: [0, 1]
blocks:
  # Long runs where linear control relaxes slowly: the group speed of Fig. 3b at small N.
  - set: {steps: 500000, thermalize: 50000, sample_every: 1000, corr_every: 10000,
          checkpoint_every: 50000}
    grid:
      law:
        - {control: linear, g: 1.0e-3}
        - {control: linear, g: 1.0e-2}
      L: [3, 4, 6]
      seed: [0]
analysis:
  lam: 0.01
  gs: [1.0e-3, 1.0e-2, 1.0e-1, 1.0]
  fig4_L: [4, 8, 12]      # N = 64, 512, 1728
  n_blocks: 5
  xi_min_L: 4             # at L = 3 C(r) carries little xi signal
  time_window: 25.0
