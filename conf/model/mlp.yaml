# @package model.mlp
# mlp gate options (passed to auvjax.gate.fit); 'name' marks the model as selected
name: mlp
