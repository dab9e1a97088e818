# @package model.light_lstm
# light_lstm gate options (passed to auvjax.gate.fit)
{}
