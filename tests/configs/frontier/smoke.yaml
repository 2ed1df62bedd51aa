# A seconds-long frontier (tests): tiny boxes, short runs, two seeds. Not physics: the runs
# are far too short to be stationary; it exercises every code path of flockenv frontier.
name: frontier-smoke
out: runs/frontier/smoke
store: null                 # <out>/store
sim:
  J: 1.0
  r_c: 1.2
  v0: 0.1
  T: 5.0e-4
  dt: 0.01
run:
  sample_every: 20
  corr_every: 200
  checkpoint_every: 400
  dr: 0.25
  corr_method: exact
sizes:
  - {box: [3, 3, 3], steps: 2000, thermalize: 200}   # N_min = 27: drift
  - {box: [8, 3, 3], steps: 800, thermalize: 200}    # L_max = 8: xi
seeds: [0, 1]
families:
  linear: [0.01, 0.1, 1.0]
  quartic: [0.1, 1.0]
  marginal: [0.01, 0.1, 1.0]
learned: []
env:
  substeps: 10              # learned controllers act every 0.1 time units
reference:
  kind: simulated           # theory needs flockenv.theory.massless_correlation_length
  g: 1.0e-4
stats:
  batches: 5
  stationarity_sigmas: 3.0
dominance:
  sigmas: 2.0
  grid: 201
workers: 1
threads_per_worker: 1
