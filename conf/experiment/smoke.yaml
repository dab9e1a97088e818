# @package _global_
# smoke: the whole pipeline in well under a minute on a 2-core CPU (3 contexts x 3,000 s,
# windows of 20 samples, every model for a few epochs, small baseline grids).
experiment_name: smoke
data:
  num_contexts: 3
  duration_s: 3000
  series_length: 20
train:
  max_epochs: 3
  batch_size: 32
  progress: false
model:
  svm:
    grid: {C: [10.0], gamma: [scale]}
    svm_max_samples: 1000
  rf:
    grid: {n_estimators: [50], max_depth: [12]}
  svm_window:
    grid: {C: [10.0], gamma: [scale]}
    svm_max_samples: 1000
  rf_window:
    grid: {n_estimators: [50], max_depth: [12]}
  minirocket:
    n_kernels: 2000
