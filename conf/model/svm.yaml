# @package model.svm
# SVC(kernel="rbf", decision_function_shape="ovo"): grid over C and gamma, chosen on validation.
name: svm
grid:
  C: [1.0, 10.0, 100.0]
  gamma: [scale, 0.1, 1.0]
svm_max_samples: 5000    # O(N^2): fitted on a stratified subsample of at most this many samples
eval_windows_per_class: null  # select and score on this many evenly spaced windows a class (null: all; see auvjax.run)
