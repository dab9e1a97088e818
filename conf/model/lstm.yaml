# @package model.lstm
# lstm gate options (passed to auvjax.gate.fit)
{}
