# PRE-REGISTRATION (committed before any run; issue #26): flock_v1_poly.yaml with
#   unstable: fail, otherwise the same question, statistic, stopping rule, budget, seeds and
#   reporting (that config's header holds them, and its cost estimate applies).
# Why a second registration: flock_v1_poly.yaml scores a candidate whose run became
#   unstable (a runaway speed ended its burn-in or episode) by the evaluation's reward over
#   the steps it ran. Its seed 1 (30 generations, not converged) ended on a law,
#   c = (-0.001, +0.011, -0.005), that runs away within 16-77 time units of the burn-in at
#   both sizes and scores +0.51 on two validation seeds, above the marginal-like
#   c = (0, 0, 0.08) (+0.41, stable) and zero force (-2.84, stable). Here such a candidate
#   gets the fitness BAD_FITNESS (below every stable one), and an unstable incumbent no
#   validated value. The runs of flock_v1_poly.yaml are reported as they are, under their
#   own registration.
# Statistic, stopping rule: as flock_v1_poly.yaml; the learning curve, history.csv and the
#   summary also count the unstable runs of every generation (columns unstable,
#   validated_unstable).
# Runs (3 optimiser seeds from zero force):
#   python -m agents.es docs/studies/learning/configs/es/flock_v1_poly_stable.yaml seed=0 output=runs/es/flock_v1_poly_stable_s0
#   python -m agents.es docs/studies/learning/configs/es/flock_v1_poly_stable.yaml seed=1 output=runs/es/flock_v1_poly_stable_s1
#   python -m agents.es docs/studies/learning/configs/es/flock_v1_poly_stable.yaml seed=2 output=runs/es/flock_v1_poly_stable_s2
family: poly
family_options: {degree: 3}
start: zero
eval_config: configs/eval/flock_v2.yaml
eval_overrides: []
sizes: null
popsize: 8
k_seeds: 4
seed: 0
seed_base: 1000000
seed_stride: 1000
validation_seeds: [900000, 900001, 900002, 900003, 900004, 900005, 900006, 900007]
validate_every: 2
sigma0: 0.05
diagonal: false
max_generations: 30
sigma_stop_fraction: 0.2
min_generations: 6
workers: 2
output: runs/es/flock_v1_poly_stable
tensorboard: true
unstable: fail
