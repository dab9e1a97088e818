# @package model.residual
# The physics-residual gate: one planar model per context, identified by least squares
# from the first fit_samples training samples of that context; a window goes to the
# model with the smallest acceleration residual.
name: residual
fit_samples: 600      # samples per context (600 s at 1 Hz)
ridge: 1.0e-8         # relative ridge of the least squares
sigma_floor: 1.0e-3   # residual std floor, relative to the accelerations' std
