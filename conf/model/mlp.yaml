# @package model.mlp
# mlp gate options (passed to auvjax.gate.fit)
{}
