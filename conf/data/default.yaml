# Dataset generation and windowing; the schema is auvjax.config.DataConfig.
path: null              # HDF5 file; null: cache file keyed by a hash of this config
cache_dir: null         # null: $AUVJAX_CACHE or ~/.cache/auvjax
num_contexts: 10
duration_s: 40000.0     # s per context (the paper: 40,000 s)
sample_rate_hz: 1.0     # Hz (the paper: 1 Hz)
seed: 0
amplitude: 12.0         # command units, within the thrusters' +-13
period_range_s: [20.0, 70.0]   # sinusoid period ~ U[20, 70] s (the paper)
period_hold_s: 1000.0          # ... redrawn every 1000 s
damage_factor: 0.5      # gain of the damaged thruster (class 1)
damping_factor: 2.0     # surge / yaw damping factor (classes 2 and 4)
random_range: [0.5, 3.0]       # random contexts: factors ~ U[0.5, 3] (the paper)
solver: tsit5           # fixed-step tableau: rk4 | tsit5 | dopri5 | dopri8 | bosh3 | heun
substeps: 3             # fixed steps per sample (h = 1/3 s)
adaptive: false         # true: diffrax PID step-size control with rtol/atol
rtol: 1.0e-8
atol: 1.0e-10
series_length: 100      # window length l (samples)
stride: null            # null: stride = series_length (N = n x l, as in the paper)
eval_stride: null       # val/test window stride; null: = stride (e.g. stride=10 eval_stride=100)
train_jitter: 0         # LSTM gates: each step trains on a window starting 0..train_jitter samples after its grid start (e.g. stride - 1)
noise_std: 0.0          # Gaussian sensor noise std (one value or one per feature)
noise_seed: 1
train_noise: fixed      # fixed: one noise draw for all splits; resample: neural gates get a fresh draw every batch
noise_condition_std: [0.01, 0.01, 0.02, 0.01, 0.01, 0.02, 0.2, 0.2, 0.2]   # noise=both: udot vdot rdot u v r th1-3
features: [udot, vdot, rdot, u, v, r, th1, th2, th3]
