# @package model.light_lstm
# light_lstm gate options (passed to auvjax.gate.fit); 'name' marks the model as selected
name: light_lstm
readout: last  # what the head reads: the top LSTM's last hidden state (the paper's) or their mean over the window
members: 1  # > 1: an ensemble of this many gates, seeds train.seed, train.seed + 1, ... (mean log-probability)
