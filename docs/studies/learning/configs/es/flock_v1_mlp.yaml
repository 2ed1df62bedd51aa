# PRE-REGISTRATION (committed before any run; issue #26)
# Question: does separable CMA-ES over a shared MLP of the bird's own speed only
#   (u = |v|/v0 -> 8 -> 8 -> 1, tanh, force = 0.02 x output; 97 parameters; start: zero force
#   (the output layer zero), and once the linear law g = 0.1 fitted on u in [0.5, 1.5]), scored by the task's
#   own evaluation, find marginal-like control (zero slope of f(u) at u = 1, a flat
#   plateau around v0) on flock_v1's task (protocol flock_v2: substeps 10, marginal warm start,
#   reference warm start + 200-unit burn-in under the candidate + measured episode)?
# Statistic: fitness = the evaluation's reward (mean over 3^3 and 64x4x4 of the seed-mean
#   reward per step) on k_seeds = 4 seeds per size shared by the generation (paired
#   ranking); learning curve = the CMA mean re-scored on 8 fixed validation seeds per
#   size every 2 generations (± its seed standard error).
# Stopping rule: validated gain over the last quarter of generations < 1 se AND
#   sigma < 0.2 sigma0 (after >= 6 generations); else max_generations = 40 ("not converged").
# Budget: 40 generations x 12 candidates x 4 seeds x 2 sizes (+ 21 validations x 16 runs).
# Reported whatever it says: history.csv, f(u) of the incumbent, learning_curve.png,
#   summary.json (best_x, converged, stopping reason), and the final incumbent
#   scored by `flockenv evaluate configs/eval/flock_v2.yaml` against the reference on the evaluation seeds, with the
#   paired difference ± se, whether or not it beats the reference.
# ESTIMATE (measured on this 2-core machine under load ~2, one process, full protocol,
#   poly linear start): one candidate x one seed = 3.2 s at 3^3 (22000 decisions) + 44.4 s
#   at 64x4x4 (burn-in 15.8 s, episode 28.6 s incl. all-pairs xi) = 47.6 s; the reference
#   warm starts of one seed (shared by the generation) 1.0 + 9.9 = 10.9 s. Cost is
#   dominated by 64x4x4 particle-steps (41 M per candidate-seed), so it scales with
#   popsize x k_seeds; the mlp forward pass (measured 207 us per call at N = 1024, 29 us
#   at N = 27) adds ~1 s (~2%) per candidate-seed.
#   This run: 48 candidate-seeds + 4 warm starts per generation = 2329 s CPU, ~1165 s
#   on 2 workers; a validation (8 seeds) ~234 s every 2 generations: ~21 min per
#   generation, ~14 h for the full 40 generations (less if it converges).
# RE-MEASURED on a quiet machine (2026-12-21, one worker, nothing else running): one
#   generation of popsize 2 x 1 seed + 1 validation seed (3 candidate-seeds and 2 warm
#   starts) took 55 s, ~17 s per candidate-seed: ~7.5 min per generation on 2 workers,
#   ~5 h for 40 generations (the estimate above was taken under a load of ~2).
# AMENDED 2026-12-24, before any run of this config: unstable: fail. A candidate with a run
#   that became unstable (a runaway speed ended its burn-in or episode) gets the fitness
#   BAD_FITNESS, and an unstable incumbent no validated value. Why: under the default
#   (unstable: score) the evaluation scores such a run on the steps it ran, and
#   flock_v1_poly.yaml seed 1 converged onto a law that runs away within tens of time units
#   (agents/es/config.py, "Why unstable: fail"). The task, its reward and the evaluation
#   are unchanged; the final evaluation reports unstable runs as such.
# Runs (issue #26: 3 optimiser seeds from zero force per family, plus one from linear g = 0.1 for the MLP):
#   python -m agents.es docs/studies/learning/configs/es/flock_v1_mlp.yaml seed=0 output=runs/es/flock_v1_mlp_s0
#   python -m agents.es docs/studies/learning/configs/es/flock_v1_mlp.yaml seed=1 output=runs/es/flock_v1_mlp_s1
#   python -m agents.es docs/studies/learning/configs/es/flock_v1_mlp.yaml seed=2 output=runs/es/flock_v1_mlp_s2
#   python -m agents.es docs/studies/learning/configs/es/flock_v1_mlp.yaml seed=0 start=linear output=runs/es/flock_v1_mlp_linstart
family: mlp
family_options: {hidden: [8, 8], a_scale: 0.02, input_scale: 2.0}
start: zero
eval_config: configs/eval/flock_v2.yaml
eval_overrides: []
sizes: null
popsize: 12
k_seeds: 4
seed: 0
seed_base: 1000000
seed_stride: 1000
validation_seeds: [900000, 900001, 900002, 900003, 900004, 900005, 900006, 900007]
validate_every: 2
sigma0: 0.3
diagonal: true
max_generations: 40
sigma_stop_fraction: 0.2
min_generations: 6
workers: 2
output: runs/es/flock_v1_mlp
tensorboard: true
unstable: fail
