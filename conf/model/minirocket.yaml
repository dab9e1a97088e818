# @package model.minirocket
# MiniRocket (aeon, the 'tsc' extra): random convolutional features + RidgeClassifierCV.
name: minirocket
n_kernels: 10000
