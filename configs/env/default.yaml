# flock_v0 defaults (identical to FlockEnvConfig; tests/env checks it). Every key is an
# argument of flockenv.env.parallel_env. Units: lengths in lattice spacings (density 1),
# time in units of 1/J, speeds in units of v0.
env:
  # physics: flockenv.sim.SimConfig's fields and defaults (forwarded with control: external),
  # except L, T, neighbours (ENV_PHYSICS_DEFAULTS in flockenv/env/config.py says why)
  L: 8                  # cube side; N = L^3 = 512 birds
  box: null             # or [L1, L2, L3]
  J: 1.0                # alignment strength (1/time)
  interaction: metric   # or topological (n_c nearest)
  r_c: 1.2              # metric radius: 6 neighbours on the starting lattice
  n_c: 6
  v0: 1.0               # reference speed
  v0_spread: 0.0        # relative spread of per-bird v0_i (heterogeneous flocks)
  T: 0.01               # noise: variance 2 T dt per component (polarization ~0.997)
  dt: 0.01              # physics time step
  init: lattice         # lattice | random | snapshot
  init_file: null
  neighbours: auto      # neighbour method; trajectories are identical for all
  skin: 0.4
  max_speed_factor: 20.0  # speed > 20 max(v0) terminates the episode (unstable)
  # episode, actions, observations
  substeps: 1           # physics steps per env step (action held)
  max_cycles: 1000      # env steps per episode (truncation)
  a_max: 5.0            # actions (speed force, units of F_sc) clipped to [-a_max, a_max]
  features: [nbr_speed, alignment, nbr_count]   # after the fixed [speed, ref_speed]
  speed_obs_max: 4.0    # clip of speed-like observations (units of v0_i)
  obs_dtype: float32
  # reward: w_corr xi/L - w_drift ((s - v0)/v0)^2 - w_ind ((v_i - v0_i)/v0_i)^2
  w_corr: 1.0
  w_drift: 3.0
  w_ind: 0.0
  corr_every: 50        # env steps between xi refreshes
  corr_dr: 0.25         # C(r) bin width (length)
  corr_min_pairs: 0.1   # C(r) bins with < 0.1 N ordered pairs count as empty (noise)
  corr_method: auto     # all pairs up to N = 8192, FFT estimator above
  unstable_penalty: 1.0
  # warm start from cached thermalised snapshots
  warm_start: none      # none | linear | marginal | quartic | zero
  warm_start_time: 100.0  # time units
  warm_start_g: 1.0
  warm_start_lam: 1.0
  warm_start_seed: 0
  n_snapshots: 1
  snapshot_dir: null    # default $FLOCKENV_CACHE or ~/.cache/flockenv/snapshots
  # rendering
  render_mode: null     # human | rgb_array
  render_size: 320      # pixels
