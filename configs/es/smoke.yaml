# PRE-REGISTRATION (tests only; never reported as a result)
# Question: does the ES loop run end to end (fitness = the evaluation's policy path,
#   mirrored CMA-ES, validation, checkpoint/resume, outputs)?
# Statistic: none; the runs are 2 generations on tiny flocks (3^3 and 4 x 3 x 3) and
#   episodes of 4 time units after a 2-unit warm start and a 2-unit burn-in.
# Stopping rule and budget: max_generations = 2 (it never converges).
# Reported: nothing; tests/agents/test_es.py checks the machinery.
family: poly
family_options: {degree: 3}
start: linear
eval_config: configs/eval/flock_v2.yaml
eval_overrides:
  - episode.min_steps=40
  - episode.max_steps=40
  - thermalize.min_time=2.0
  - thermalize.marginal_time=2.0
  - thermalize.policy_time=2.0
sizes: [3, [4, 3, 3]]
popsize: 4
k_seeds: 2
seed: 0
validation_seeds: [900000, 900001]
validate_every: 1
sigma0: 0.05
max_generations: 2
sigma_stop_fraction: 0.2
min_generations: 4
workers: 1
output: runs/es/smoke
tensorboard: true
