# @package model.rf_window
# The random forest pooled over each window (mean log-probability of its samples);
# grid chosen on window-level validation accuracy.
name: rf_window
grid:
  n_estimators: [100, 300]
  max_depth: [null, 20]
