# @package _global_
# hundred_classes: D100, 100 contexts x 40,000 s, windows of 100 samples; the two LSTMs
# (the paper's Table IV).
defaults:
  - override /model: [lstm, light_lstm]
experiment_name: hundred_classes
data:
  num_contexts: 100
  duration_s: 40000
  series_length: 100
