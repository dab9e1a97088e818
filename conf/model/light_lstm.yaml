# @package model.light_lstm
# light_lstm gate options (passed to auvjax.gate.fit); 'name' marks the model as selected
name: light_lstm
