# The embedded default run of `flockenv simulate` (flockenv.simulate.DEFAULT_CONFIG; a test
# checks that they agree). Units: lengths in lattice spacings (density 1), time in 1/J.
#
# v0 = 0.1 with T = 5e-4 is the weak-rewiring regime of the paper's Methods: the velocity
# statistics equal those of v0 = 1, T = 0.05 (T / v0^2 is what matters; polarization ~0.987),
# but birds move 10x less relative to each other, so the neighbour count stays at 6.0-6.3
# over 200 time units instead of drifting from 6 to 13.
sim:
  L: 16              # cube side; N = L^3 = 4096 birds (density 1)
  control: marginal  # F = 8 lam / v0^6 v (v0^2 - v^2)^3
  lam: 1.0           # marginal amplitude (1/time)
  v0: 0.1            # reference speed (length/time)
  T: 5.0e-4          # effective temperature (noise variance 2 T dt per component)
  dt: 0.01           # the paper's marginal time step
run:
  seed: 0
  steps: 20000       # 200 time units of production
  thermalize: 2000
  # No output key: exactly this run writes runs/default.npz, a variation of it
  # (`flockenv simulate configs/sim/default.yaml L=8`) runs/<hash of its config>.npz.
  # Set run.output (or --out) to choose the file.
