# Baseline ranking on the flock_v2 task: flock_v1's physics, reward and weights with the
# protocol as the env's defaults (flockenv.env.config.FLOCK_V2_DEFAULTS): ten physics steps
# per decision, xi every time unit, a warm start under the reference law (marginal
# lam = 0.01, 200 time units) and episodes per size (2000 time units at N = 27, 200.2 at
# N = 1024). The `episode:` and `thermalize:` sections come from the task
# (flockenv.env.config.TASK_PROTOCOLS: configs/eval/flock_v1.yaml's numbers in env steps of
# ten physics steps), so they are not repeated here; a section given here overrides them
# field by field.
#   flockenv evaluate configs/eval/flock_v2.yaml [--policy runs/ppo/x --policy mypkg.mod:ctrl]
# A --policy starts from the reference's warm start and burns in under itself for
# thermalize.policy_time (default max(min_time, marginal_time) = 200 time units) first.
# Its numbers are not flock_v1's table: every law here decides every 0.1 time units
# (sample-and-hold), not at every physics step.
task: flock_v2
env:
  features: []          # the controllers read only speed and ref_speed (a PPO run brings its own)
controllers:
  - {name: linear, g: 1.0e-2}
  - {name: linear, g: 3.0e-2}
  - {name: linear, g: 1.0e-1}
  - {name: linear, g: 3.0e-1}
  - {name: linear, g: 1.0}
  - {name: marginal, lam: 3.0e-3}
  - {name: marginal, lam: 1.0e-2}
  - {name: marginal, lam: 3.0e-2}
  - {name: zero}
sizes:
  - {L: 3, seeds: [40, 41, 42, 43, 44, 45, 46, 47]}   # N = 27: the drift end (cheap)
  - {box: [64, 4, 4], seeds: [40, 41, 42, 43, 44]}    # N = 1024: the correlation end
seeds: [40, 41, 42, 43, 44]
workers: 2
threads_per_worker: 1
batch: 8                # the N = 27 episodes of the built-in laws 8 at a time, in lock step
batch_max_n: 256
output: runs/eval/flock_v2
cache_dir: null
reference: marginal lam=0.01
