# "Does learning find marginal control?" on the flock_v1 task (tau = 0.05, the drift end N = 27
# and the correlation end 64x4x4, reward xi/xi_ref - 2.5 |s_avg/v0 - 1|; README, "The flock_v1
# task"): PPO with difference credit, the polynomial law search and the analysis of both, each
# stage the config that produced the committed figures (docs/studies/learning/figures/learning_v1/,
# docs/studies/learning/figures/search_v1/). About 25 min on this 2-core machine (PPO ~13, search ~10, analysis ~2):
#   flockenv experiment docs/studies/learning/configs/experiment/flock_v1.yaml
output: runs/experiment/flock_v1
train:
  config: docs/studies/learning/configs/train/flock_v1_difference.yaml
search:
  - name: poly
    config: docs/studies/learning/configs/search/flock_v1.yaml
analyze:
  config: docs/studies/learning/configs/analyze/flock_v1.yaml
