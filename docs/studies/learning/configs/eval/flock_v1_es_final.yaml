# PRE-REGISTRATION (committed before any ES run has finished; issue #26)
# Question: does a group-level learner's law (the ES runs of docs/studies/learning/configs/es/flock_v1_{poly,mlp,actor}.yaml)
#   beat the best linear law, and how does it stand against the marginal law, on flock_v1's
#   task (protocol flock_v2) -- on 128 fresh seeds per size, never trained, validated or
#   evaluated on before (3000000 .. 3000127; the ES streams are 1000000 + 1000 g + k,
#   g <= 40, and 900000 .. 900007; configs/eval's other sets are below 10^5)?
# Every law is scored through the same policy path (the reference's warm start, a 200-unit
#   burn-in under the law itself, the measured episode; decisions every 0.1 time units):
#   the two baselines as policies (baseline:linear:g=0.1, baseline:marginal:lam=0.01) beside
#   each ES run folder (its summary.json best_x), so no law is favoured by its start or by
#   the built-in rows' shorter flock age. The built-in rows of the same two laws are kept
#   as a check of the protocol (they are not the comparison).
# Statistic, per ES run: the difference of the size-averaged reward against
#   "linear g=0.1 (policy)" and against "marginal lam=0.01 (policy)", paired by seed
#   (sqrt(sum_z Var(d_z) / n_z) / n_sizes, as the evaluation's leaderboard pairs: computed by
#   agents.es.report.compare(records, "linear g=0.1 (policy)") on runs.jsonl), with the
#   unpaired seed noise too. Target (issue #26): the best shape-free law (mlp or actor) beats
#   linear g = 0.1 by >= 3 paired sigma in >= 2 of 3 optimiser seeds. Reported whatever it says.
# Run (after the ES runs; each folder one --policy):
#   flockenv evaluate docs/studies/learning/configs/eval/flock_v1_es_final.yaml \
#     --policy runs/es/flock_v1_poly_s0 --policy runs/es/flock_v1_poly_s1 --policy runs/es/flock_v1_poly_s2 \
#     --policy runs/es/flock_v1_mlp_s0 --policy runs/es/flock_v1_mlp_s1 --policy runs/es/flock_v1_mlp_s2 \
#     --policy runs/es/flock_v1_mlp_linstart \
#     --policy runs/es/flock_v1_actor_s0 --policy runs/es/flock_v1_actor_s1 --policy runs/es/flock_v1_actor_s2
#     --policy runs/es/flock_v1_poly_stable_s0 --policy runs/es/flock_v1_poly_stable_s1 \
#     --policy runs/es/flock_v1_poly_stable_s2
# AMENDED 2026-12-24, before it ran: the runs of flock_v1_poly_stable.yaml are added (the poly
#   family under unstable: fail; why: that config's header). A law with an unstable run on
#   these seeds is reported as unstable (the leaderboard's flag, runs.csv's terminated) with
#   the number of such runs, and does not count as beating a baseline.
# AMENDED 2026-12-25, before it ran: it may run in parts, the same command with --resume
#   (output runs/eval/flock_v1_es_final): the baselines and the finished ES runs first, the
#   other runs added as they finish. A job's record does not depend on which jobs ran beside
#   it (records are bitwise those of one run each), and the runs of an ES folder whose files
#   changed since are scored again (the job fingerprints of flockenv evaluate --resume). Seeds,
#   laws and statistic are unchanged.
# Cost estimate (2-core machine, quiet): ~8.5 s per (law, seed) over both sizes (3^3 in lock
#   step), 12 laws x 128 seeds ~ 3.6 CPU-hours, ~1.8 h on 2 workers.
task: flock_v2
env:
  features: []
controllers:
  - {name: linear, g: 1.0e-1}
  - {name: marginal, lam: 1.0e-2}
policies:
  - baseline:linear:g=0.1
  - baseline:marginal:lam=0.01
sizes:
  - {L: 3}
  - {box: [64, 4, 4]}
seeds: [
  3000000, 3000001, 3000002, 3000003, 3000004, 3000005, 3000006, 3000007,
  3000008, 3000009, 3000010, 3000011, 3000012, 3000013, 3000014, 3000015,
  3000016, 3000017, 3000018, 3000019, 3000020, 3000021, 3000022, 3000023,
  3000024, 3000025, 3000026, 3000027, 3000028, 3000029, 3000030, 3000031,
  3000032, 3000033, 3000034, 3000035, 3000036, 3000037, 3000038, 3000039,
  3000040, 3000041, 3000042, 3000043, 3000044, 3000045, 3000046, 3000047,
  3000048, 3000049, 3000050, 3000051, 3000052, 3000053, 3000054, 3000055,
  3000056, 3000057, 3000058, 3000059, 3000060, 3000061, 3000062, 3000063,
  3000064, 3000065, 3000066, 3000067, 3000068, 3000069, 3000070, 3000071,
  3000072, 3000073, 3000074, 3000075, 3000076, 3000077, 3000078, 3000079,
  3000080, 3000081, 3000082, 3000083, 3000084, 3000085, 3000086, 3000087,
  3000088, 3000089, 3000090, 3000091, 3000092, 3000093, 3000094, 3000095,
  3000096, 3000097, 3000098, 3000099, 3000100, 3000101, 3000102, 3000103,
  3000104, 3000105, 3000106, 3000107, 3000108, 3000109, 3000110, 3000111,
  3000112, 3000113, 3000114, 3000115, 3000116, 3000117, 3000118, 3000119,
  3000120, 3000121, 3000122, 3000123, 3000124, 3000125, 3000126, 3000127
]
workers: 2
threads_per_worker: 1
batch: 32
batch_max_n: 256
output: runs/eval/flock_v1_es_final
cache_dir: null
reference: marginal lam=0.01
