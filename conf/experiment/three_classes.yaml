# @package _global_
# three_classes: 3 contexts x 40000 s at 1 Hz, windows of 100 samples.
experiment_name: three_classes
data:
  num_contexts: 3
  duration_s: 40000
  series_length: 100
