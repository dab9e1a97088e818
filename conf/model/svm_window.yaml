# @package model.svm_window
# The RBF SVM (Platt-scaled probabilities) pooled over each window; grid chosen on
# window-level validation accuracy.
name: svm_window
grid:
  C: [1.0, 10.0, 100.0]
  gamma: [scale, 0.1, 1.0]
svm_max_samples: 5000
eval_windows_per_class: null  # select and score on this many evenly spaced windows a class (null: all; see auvjax.run)
