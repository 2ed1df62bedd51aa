# Equilibration / scale-free check of marginal control (issue 5, claim a): xi/L against L and
# against time for two marginal amplitudes, 1000 time units per run (vs 300 in the quick
# reproduction). Run: flockenv sweep configs/sweep/marginal_equilibration.yaml --workers 1
# Units: lengths in lattice spacings (density 1), time in 1/J, speeds in v0 = 0.1
# (weak-rewiring regime: T / v0^2 = 0.05, polarization ~0.987).
name: marginal-equilibration
store: runs/sweeps/marginal_equilibration
base:
  sim:
    control: marginal
    J: 1.0
    v0: 0.1
    T: 5.0e-4          # = T 0.05 at v0 = 1
    dt: 0.01
  run:
    steps: 100000      # 1000 time units
    thermalize: 2000
    sample_every: 500
    corr_every: 5000
    checkpoint_every: 20000
grid:
  lam: [0.1, 0.01]
  L: [4, 6, 8, 12, 16]
  seed: [0]
