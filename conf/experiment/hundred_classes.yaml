# @package _global_
# hundred_classes: 100 contexts x 40000 s at 1 Hz, windows of 100 samples.
experiment_name: hundred_classes
data:
  num_contexts: 100
  duration_s: 40000
  series_length: 100
