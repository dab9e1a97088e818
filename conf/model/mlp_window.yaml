# @package model.mlp_window
# The per-sample MLP pooled over each window (mean log-probability of its samples).
name: mlp_window
