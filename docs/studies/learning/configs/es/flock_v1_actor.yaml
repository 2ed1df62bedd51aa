# PRE-REGISTRATION (committed before any run; issue #26)
# Question: does separable CMA-ES over the PPO runs' actor network itself -- the inputs,
#   standardisation, architecture and action scale of configs/train/flock_v1_impulse_drift_norm.yaml
#   (columns speed, ref_speed, nbr_speed, speed_diff, alignment, nbr_count visible;
#   mean_speed, polarization masked; 8 -> 64 -> 64 -> 1, tanh; force = 0.002 x output;
#   4801 parameters; agents.es.actor), shared by every bird and scored by the task's own
#   evaluation, find marginal-like control on flock_v1's task (protocol flock_v2:
#   substeps 10, marginal warm start, reference warm start + 200-unit burn-in under the
#   candidate + measured episode)? "Same network, same task": group-level ES against
#   per-bird PPO, whose runs with this network are the learning study's PPO rows.
# Start: zero force (SB3-style orthogonal hidden layers, gain sqrt 2, from
#   SeedSequence(0); action head zero). sigma0 = 0.1: an output-layer step of that size
#   moves the force by ~0.002 x 0.1 x sqrt(64) x 0.5 ~ 4e-4, a fifth of linear g = 0.1's
#   force at a 10 % speed error; CMA-ES adapts it.
# Inputs' center/scale: fixed here (the values observation_standardisation computes for
#   that training config on 2026-12-24; written out so that a resumed or repeated run
#   cannot drift with a recomputed warm start).
# Statistic: fitness = the evaluation's reward (mean over 3^3 and 64x4x4 of the seed-mean
#   reward per step) on k_seeds = 4 seeds per size shared by the generation (paired
#   ranking); learning curve = the CMA mean re-scored on 8 fixed validation seeds per
#   size every 2 generations (± its seed standard error).
# Stopping rule: validated gain over the last quarter of generations < 1 se AND
#   sigma < 0.2 sigma0 (after >= 6 generations); else max_generations = 40 ("not converged").
# Budget: 40 generations x 16 candidates x 4 seeds x 2 sizes (+ 20 validations x 16 runs).
# Reported whatever it says: history.csv, the probed force of the incumbent (flockenv
#   analyze), learning_curve.png, summary.json (best_x, converged, stopping reason), and
#   the final incumbent scored against linear g = 0.1 and marginal lam = 0.01 on fresh
#   evaluation seeds through the same policy path, paired, whether or not it wins.
# ESTIMATE (2026-12-24, one worker, machine under a load of ~3.7 from other runs): one
#   candidate x one seed = 19.6 s at 64x4x4 and 6.9 s at 3^3 (a poly law on the same runs:
#   11.0 s and 5.4 s): the forward pass of this network at N = 1024 and the neighbour
#   features make a candidate ~1.5x a poly law's. On a quiet machine ~1.5 x 8.5 s per
#   candidate-seed: 64 per generation on 2 workers ~7 min, ~5 h for 40 generations.
# AMENDED 2026-12-24, before any run of this config: unstable: fail. A candidate with a run
#   that became unstable (a runaway speed ended its burn-in or episode) gets the fitness
#   BAD_FITNESS, and an unstable incumbent no validated value. Why: under the default
#   (unstable: score) the evaluation scores such a run on the steps it ran, and
#   flock_v1_poly.yaml seed 1 converged onto a law that runs away within tens of time units
#   (agents/es/config.py, "Why unstable: fail"). The task, its reward and the evaluation
#   are unchanged; the final evaluation reports unstable runs as such.
# Runs (issue #26: 3 optimiser seeds from zero force):
#   flockenv search-es docs/studies/learning/configs/es/flock_v1_actor.yaml seed=0 --out runs/es/flock_v1_actor_s0
#   flockenv search-es docs/studies/learning/configs/es/flock_v1_actor.yaml seed=1 --out runs/es/flock_v1_actor_s1
#   flockenv search-es docs/studies/learning/configs/es/flock_v1_actor.yaml seed=2 --out runs/es/flock_v1_actor_s2
family: actor
family_options:
  train_config: configs/train/flock_v1_impulse_drift_norm.yaml
  center: [0.9164046049118042, 1.0, 0.9357343316078186, -0.0019407280487939715, 0.9919278919696808, 0.09375, 0.9578351974487305, 0.9725797176361084]
  scale: [0.22302037477493286, 1.0, 0.21087784647941588, 0.09065922349691391, 0.011142104864120483, 0.0078125, 0.19933566451072693, 0.019001394510269165]
start: zero
eval_config: configs/eval/flock_v2.yaml
eval_overrides: []
sizes: null
popsize: 16
k_seeds: 4
seed: 0
seed_base: 1000000
seed_stride: 1000
validation_seeds: [900000, 900001, 900002, 900003, 900004, 900005, 900006, 900007]
validate_every: 2
sigma0: 0.1
diagonal: true
max_generations: 40
sigma_stop_fraction: 0.2
min_generations: 6
workers: 2
output: runs/es/flock_v1_actor
tensorboard: true
unstable: fail
