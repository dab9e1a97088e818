# python -m auvjax.monitor: online context detection on simulated switch missions (or a log).
defaults:
  - data: default
  - train: default
  - vehicle: dagon
  - hydra: default
  - _self_

gate: null                  # a saved gate directory (recurrent or residual, or an ensemble of them); null: train gate_model
gate_model: light_lstm      # the default gate's network, trained for `data`'s contexts and cached
gate_training: [stream, windows]   # stream: on switch missions, per-step loss (the selected gate);
                                   # windows: on the dataset's windows (the paper's); first is selected
gate_options: {}            # extra auvjax.gate.fit options of the window-trained gate
stream_training:            # the missions the stream-trained gate learns from (seeds != the monitor's)
  missions: 1200
  val_missions: 200
  mission_s: 600.0
  switch_range_s: [100.0, 500.0]
  seed: 1000
  init_gate: null           # a saved window gate (same model, classes) to fine-tune instead of a fresh start
  train: {batch_size: 32}   # overrides of `train` for it (missions are few and long)
compare_residual: true      # also stream the physics-residual gate
residual:
  fit_samples: 600          # samples per context for its experts
  memory_s: 10.0            # forgetting time constant of its streaming likelihood, s
  sigma_floor: 1.0e-3       # its experts' smallest residual std, relative to the accelerations' std
                            # (a real log: the identified model's own error, e.g. 0.43 for Dagon)
log: null                   # replay a log (CSV/HDF5) instead of missions
log_columns: null           # the log's own column names by auvjax's, e.g. {u: surge, t: time_s}
log_sample_period_s: 0.25   # the sample period of a log without a time column, s
log_resample: true          # a log at another rate than the gates': replayed resampled to theirs
missions: 20                # switch missions ...
mission_s: 2000.0           # ... of this length, s
switch_range_s: [500.0, 1500.0]   # switch time ~ U[low, high], s
num_classes: null           # contexts the gates know and the missions switch among (null: data's)
k: 10                       # a context is declared after k consecutive samples voting for it: their argmax ...
min_prob: 0.0               # ... with a probability of at least min_prob (a less sure sample breaks the run)
calibration:                # pick each gate's (k, min_prob) on missions of another seed (missions: 0 = use k, min_prob):
  missions: 50              # the shortest median delay there with no missed switch and at most
  seed: 1                   # max_false_per_10000s false switches; never the evaluation missions' seed
  max_false_per_10000s: 1.0
  k: [5, 10, 15, 20, 30]
  min_prob: [0.0, 0.5, 0.8, 0.9, 0.95, 0.99]
noise: false                # true: sensor noise data.noise_condition_std on training data and missions
seed: 0                     # missions' seed

train:                      # the quick D10 recipe of experiments/reproduce.sh
  batch_size: 128
  learning_rate: 2.0e-3
  max_epochs: 80
