# Seconds-long end-to-end run of the experiment pipeline (tests).
output: runs/experiment/smoke
train:
  config: configs/train/smoke.yaml
search:
  - name: poly
    config: configs/search/smoke.yaml
analyze:
  config: tests/configs/analyze/smoke.yaml
