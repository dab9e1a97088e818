# @package model.rf
# RandomForestClassifier: grid over n_estimators and max_depth, chosen on validation.
name: rf
grid:
  n_estimators: [100, 300]
  max_depth: [null, 20]
