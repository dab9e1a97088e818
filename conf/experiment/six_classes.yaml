# @package _global_
# six_classes: 6 contexts x 40000 s at 1 Hz, windows of 100 samples.
experiment_name: six_classes
data:
  num_contexts: 6
  duration_s: 40000
  series_length: 100
