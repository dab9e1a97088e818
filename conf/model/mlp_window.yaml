# @package model.mlp_window
# The per-sample MLP pooled over each window (mean log-probability of its samples).
name: mlp_window
members: 1  # > 1: an ensemble of this many gates, seeds train.seed, train.seed + 1, ... (mean log-probability)
