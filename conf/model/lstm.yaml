# @package model.lstm
# lstm gate options (passed to auvjax.gate.fit); 'name' marks the model as selected
name: lstm
