# @package _global_
# smoke: 3 contexts x 3000 s at 1 Hz, windows of 20 samples.
experiment_name: smoke
data:
  num_contexts: 3
  duration_s: 3000
  series_length: 20
