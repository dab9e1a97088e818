# auvjax main config. Pick an experiment with `experiment=NAME`
# (smoke | three_classes | six_classes | ten_classes | hundred_classes).
defaults:
  - data: default
  - sysid: default
  - vehicle: dagon
  - hydra: default
  - _self_
  - experiment: null

experiment_name: custom
