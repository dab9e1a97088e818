data:
  path: null
  cache_dir: null
  num_contexts: 10
  duration_s: 40000.0
  sample_rate_hz: 1.0
  seed: 0
  amplitude: 12.0
  period_range_s:
  - 20.0
  - 70.0
  period_hold_s: 1000.0
  damage_factor: 0.5
  damping_factor: 2.0
  random_range:
  - 0.5
  - 3.0
  solver: tsit5
  substeps: 3
  adaptive: false
  rtol: 1.0e-08
  atol: 1.0e-10
  series_length: 100
  stride: null
  eval_stride: null
  train_jitter: 0
  noise_std: 0.0
  noise_seed: 1
  train_noise: fixed
  noise_condition_std:
  - 0.01
  - 0.01
  - 0.02
  - 0.01
  - 0.01
  - 0.02
  - 0.2
  - 0.2
  - 0.2
  features:
  - udot
  - vdot
  - rdot
  - u
  - v
  - r
  - th1
  - th2
  - th3
train:
  max_epochs: 80
  batch_size: 128
  learning_rate: 0.002
  patience: 20
  min_delta: 0.0001
  lr_patience: 10
  lr_factor: 0.9
  seed: 0
  resume: true
  progress: true
  eval_batch_size: 1024
  devices: null
  ema_decay: null
  monitor: val_loss
  clip_norm: null
  weight_decay: 0.0
  distill_weight: 0.0
vehicle:
  name: dagon
  notes: 'Identified by auvjax.identify from logs; planar terms fitted, heave/roll/pitch
    from the prior. Eval NRMSE (30 s free simulation): u 0.346, v 0.614, r 0.289'
  gravity: 9.81
  rigid_body:
    mass: 75.0
    r_g:
    - 0.0
    - 0.0
    - 0.0
  buoyancy:
    force: 735.75
    r_b:
    - 0.0
    - 0.0
    - -0.03
  mass_matrix:
  - - 94.99999999999999
    - -3.7934074517470324
    - 0.0
    - 0.0
    - 0.0
    - -0.12165231312199797
  - - -3.7934074517470324
    - 127.57307942526477
    - 0.0
    - 0.0
    - 0.0
    - 12.058691779823823
  - - 0.0
    - 0.0
    - 135.0
    - 0.0
    - 0.0
    - 0.0
  - - 0.0
    - 0.0
    - 0.0
    - 5.0
    - 0.0
    - 0.0
  - - 0.0
    - 0.0
    - 0.0
    - 0.0
    - 9.0
    - 0.0
  - - -0.12165231312199797
    - 12.058691779823823
    - 0.0
    - 0.0
    - 0.0
    - 28.1873046556444
  damping:
    linear:
    - - 5.758303663154039
      - -2.0031552114167632
      - 0.0
      - 0.0
      - 0.0
      - 0.1346283153213797
    - - -2.0031552114167632
      - 4.633143492908447
      - 0.0
      - 0.0
      - 0.0
      - -3.2646069174490817
    - - 0.0
      - 0.0
      - 30.0
      - 0.0
      - 0.0
      - 0.0
    - - 0.0
      - 0.0
      - 0.0
      - 2.0
      - 0.0
      - 0.0
    - - 0.0
      - 0.0
      - 0.0
      - 0.0
      - 2.0
      - 0.0
    - - 0.1346283153213797
      - -3.2646069174490817
      - 0.0
      - 0.0
      - 0.0
      - 2.6984131529878645
    quadratic:
    - - - 32.23943541162205
        - 0.11618250462831636
        - 0.0
        - 0.0
        - 0.0
        - 0.3403211049573027
      - - 0.11618250462831636
        - 64.45237126931322
        - 0.0
        - 0.0
        - 0.0
        - 15.77352734263015
      - - 0.0
        - 0.0
        - 0.0
        - 0.0
        - 0.0
        - 0.0
      - - 0.0
        - 0.0
        - 0.0
        - 0.0
        - 0.0
        - 0.0
      - - 0.0
        - 0.0
        - 0.0
        - 0.0
        - 0.0
        - 0.0
      - - 0.3403211049573027
        - 15.77352734263015
        - 0.0
        - 0.0
        - 0.0
        - 3.8853894063177252
    - - - 8.806174661664565
        - -3.8955287660649036
        - 0.0
        - 0.0
        - 0.0
        - -11.720785680019526
      - - -3.8955287660649036
        - 33.80209442029187
        - 0.0
        - 0.0
        - 0.0
        - 1.860410305364615
      - - 0.0
        - 0.0
        - 0.0
        - 0.0
        - 0.0
        - 0.0
      - - 0.0
        - 0.0
        - 0.0
        - 0.0
        - 0.0
        - 0.0
      - - 0.0
        - 0.0
        - 0.0
        - 0.0
        - 0.0
        - 0.0
      - - -11.720785680019526
        - 1.860410305364615
        - 0.0
        - 0.0
        - 0.0
        - 15.944583091140862
    - - - 0.0
        - 0.0
        - 0.0
        - 0.0
        - 0.0
        - 0.0
      - - 0.0
        - 0.0
        - 0.0
        - 0.0
        - 0.0
        - 0.0
      - - 0.0
        - 0.0
        - 100.0
        - 0.0
        - 0.0
        - 0.0
      - - 0.0
        - 0.0
        - 0.0
        - 0.0
        - 0.0
        - 0.0
      - - 0.0
        - 0.0
        - 0.0
        - 0.0
        - 0.0
        - 0.0
      - - 0.0
        - 0.0
        - 0.0
        - 0.0
        - 0.0
        - 0.0
    - - - 0.0
        - 0.0
        - 0.0
        - 0.0
        - 0.0
        - 0.0
      - - 0.0
        - 0.0
        - 0.0
        - 0.0
        - 0.0
        - 0.0
      - - 0.0
        - 0.0
        - 0.0
        - 0.0
        - 0.0
        - 0.0
      - - 0.0
        - 0.0
        - 0.0
        - 2.0
        - 0.0
        - 0.0
      - - 0.0
        - 0.0
        - 0.0
        - 0.0
        - 0.0
        - 0.0
      - - 0.0
        - 0.0
        - 0.0
        - 0.0
        - 0.0
        - 0.0
    - - - 0.0
        - 0.0
        - 0.0
        - 0.0
        - 0.0
        - 0.0
      - - 0.0
        - 0.0
        - 0.0
        - 0.0
        - 0.0
        - 0.0
      - - 0.0
        - 0.0
        - 0.0
        - 0.0
        - 0.0
        - 0.0
      - - 0.0
        - 0.0
        - 0.0
        - 0.0
        - 0.0
        - 0.0
      - - 0.0
        - 0.0
        - 0.0
        - 0.0
        - 2.0
        - 0.0
      - - 0.0
        - 0.0
        - 0.0
        - 0.0
        - 0.0
        - 0.0
    - - - 2.0189551533682235
        - 10.534137346625737
        - 0.0
        - 0.0
        - 0.0
        - 2.752860335187562
      - - 10.534137346625737
        - 58.862709424352495
        - 0.0
        - 0.0
        - 0.0
        - 14.569411592911223
      - - 0.0
        - 0.0
        - 0.0
        - 0.0
        - 0.0
        - 0.0
      - - 0.0
        - 0.0
        - 0.0
        - 0.0
        - 0.0
        - 0.0
      - - 0.0
        - 0.0
        - 0.0
        - 0.0
        - 0.0
        - 0.0
      - - 2.752860335187562
        - 14.569411592911223
        - 0.0
        - 0.0
        - 0.0
        - 3.7646067858239665
  thrusters:
  - name: th1
    position:
    - 0.5002711536513531
    - 0.935528423918426
    - 0.0
    direction:
    - 0.8818347264006925
    - -0.47155860220529944
    - 0.0
    k_quad: 0.01351226782609562
    k_lin: 0.1441778464590618
    command_limit: 13.0
  - name: th2
    position:
    - 0.28307933832679927
    - -0.7823812364988576
    - 0.0
    direction:
    - 0.9403414755508347
    - 0.3402321403966403
    - 0.0
    k_quad: 0.06233163259471955
    k_lin: -0.3080471418778812
    command_limit: 13.0
  - name: th3
    position:
    - -1.3101325941090904
    - -0.3360777221940475
    - -0.0
    direction:
    - -0.24847683358957165
    - 0.9686378390137876
    - 0.0
    k_quad: -0.027641153950447476
    k_lin: 0.006410525422997964
    command_limit: 13.0
  source: 'auvjax.identify (defaults) on ../shared/data/dagon/dagon_runs.csv: fit
    runs 1-4, early stopping on run 5, evaluated on run 6 (experiments/results/sysid_dagon_symmetric/)'
gate: null
gate_model: light_lstm
gate_training: []
gate_options: {}
stream_training:
  missions: 1200
  val_missions: 200
  mission_s: 600.0
  switch_range_s:
  - 100.0
  - 500.0
  seed: 1000
  init_gate: null
  train:
    batch_size: 32
compare_residual: true
residual:
  fit_samples: 600
  memory_s: 10.0
  sigma_floor: 0.43
log: ../shared/data/dagon/dagon_runs.csv
log_columns: null
log_sample_period_s: 0.25
log_resample: true
missions: 20
mission_s: 2000.0
switch_range_s:
- 500.0
- 1500.0
num_classes: null
k: 10
min_prob: 0.0
calibration:
  missions: 50
  seed: 1
  max_false_per_10000s: 1.0
  k:
  - 5
  - 10
  - 15
  - 20
  - 30
  min_prob:
  - 0.0
  - 0.5
  - 0.8
  - 0.9
  - 0.95
  - 0.99
noise: false
seed: 0
