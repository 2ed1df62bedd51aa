# The embedded default run (identical to the SimConfig / RunConfig defaults; a test checks it).
# Units: lengths in lattice spacings (density 1), time in units of 1/J.
sim:
  L: 16              # cube side; N = L^3 = 4096 birds
  J: 1.0             # alignment strength
  interaction: metric
  r_c: 1.2           # 6 neighbours on the starting lattice
  control: marginal  # F = 8 lam / v0^6 v (v0^2 - v^2)^3
  v0: 1.0
  lam: 1.0
  T: 0.05            # polarization ~0.99
  dt: 0.01           # the paper's marginal time step
run:
  seed: 0
  steps: 20000       # 200 time units of production
  thermalize: 2000
  sample_every: 100
  corr_every: 1000
  checkpoint_every: 5000
  dr: 0.25
  output: runs/default.npz
