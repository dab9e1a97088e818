# @package _global_
# ten_classes: 10 contexts x 40000 s at 1 Hz, windows of 100 samples.
experiment_name: ten_classes
data:
  num_contexts: 10
  duration_s: 40000
  series_length: 100
