# Does learning find marginal control? (README section of that name.) About an hour on this
# 2-core machine: flockenv experiment configs/experiment/default.yaml
output: runs/experiment/default
train:
  config: configs/train/default.yaml     # PPO, shared policy, N = 64, 216, 512
search:
  - name: poly                           # f = sum_k c_k v (v0^2 - v^2)^k, k = 1..4
    config: configs/search/default.yaml
  - name: mlp                            # small tanh network of the bird's own speed
    config: configs/search/mlp.yaml
analyze:
  config: configs/analyze/default.yaml   # probe f(v), marginality, sizes not used in training
