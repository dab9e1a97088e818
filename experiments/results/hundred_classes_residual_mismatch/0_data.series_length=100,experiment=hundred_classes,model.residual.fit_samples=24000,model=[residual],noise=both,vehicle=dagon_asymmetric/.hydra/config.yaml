data:
  path: null
  cache_dir: null
  num_contexts: 100
  duration_s: 40000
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
sysid:
  data: ../shared/data/dagon/dagon_runs.csv
  eval_data: null
  fit_runs:
  - 1
  - 2
  - 3
  - 4
  - 5
  eval_runs:
  - 6
  val_runs: null
  sample_period_s: 0.25
  prior: dagon_provisional
  name: dagon
  damping: coupled
  linear_damping: full
  thruster_terms: both
  thrust_asymmetry: true
  fit_directions: true
  command_lead: auto
  max_command_lead: 8
  window_s: 20.0
  window_stride_s: 5.0
  substeps: 1
  steps: 1500
  eq_weight: 0.0
  learning_rate: 0.02
  refine: lm
  refine_steps: 20
  eval_every: 10
  patience: 30
  eq_steps: 100
  seed: 0
  progress: true
train:
  max_epochs: 200
  batch_size: 64
  learning_rate: 0.001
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
model:
  residual:
    name: residual
    fit_samples: 24000
    ridge: 1.0e-08
    sigma_floor: 0.001
vehicle:
  name: dagon_asymmetric
  notes: 'Identified by auvjax.identify from logs; planar terms fitted, heave/roll/pitch
    from the prior. Eval NRMSE (30 s free simulation): u 0.254, v 0.418, r 0.230'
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
    - 0.7343904928669827
    - 0.0
    - 0.0
    - 0.0
    - 1.1871446004795063
  - - 0.7343904928669827
    - 130.91696503808873
    - 0.0
    - 0.0
    - 0.0
    - 9.181723354250682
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
  - - 1.1871446004795063
    - 9.181723354250682
    - 0.0
    - 0.0
    - 0.0
    - 27.269083282735476
  damping:
    linear:
    - - 7.995122527021083
      - -2.171046699642203
      - 0.0
      - 0.0
      - 0.0
      - 1.132410620993071
    - - -2.171046699642203
      - 2.7362354369009694
      - 0.0
      - 0.0
      - 0.0
      - -2.7323757902912815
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
    - - 1.132410620993071
      - -2.7323757902912815
      - 0.0
      - 0.0
      - 0.0
      - 2.9586518371232136
    quadratic:
    - - - 25.691920001961837
        - -3.2829964080967917
        - 0.0
        - 0.0
        - 0.0
        - -4.155803974485449
      - - -3.2829964080967917
        - 70.5932434527711
        - 0.0
        - 0.0
        - 0.0
        - 12.301823785323496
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
      - - -4.155803974485449
        - 12.301823785323496
        - 0.0
        - 0.0
        - 0.0
        - 2.651138009303914
    - - - 8.044854655520693
        - -2.9360931032530004
        - 0.0
        - 0.0
        - 0.0
        - -12.659873176996975
      - - -2.9360931032530004
        - 42.7109427725642
        - 0.0
        - 0.0
        - 0.0
        - 9.215990440532554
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
      - - -12.659873176996975
        - 9.215990440532554
        - 0.0
        - 0.0
        - 0.0
        - 20.4295431808136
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
    - - - 7.151193434814619
        - 16.024697237688432
        - 0.0
        - 0.0
        - 0.0
        - 1.4482427196581225
      - - 16.024697237688432
        - 50.74612902762423
        - 0.0
        - 0.0
        - 0.0
        - 10.213303546941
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
      - - 1.4482427196581225
        - 10.213303546941
        - 0.0
        - 0.0
        - 0.0
        - 3.610650178345316
  thrusters:
  - name: th1
    position:
    - 0.15297983898113607
    - 0.7034589812346952
    - 0.0
    direction:
    - 0.9771607982086659
    - -0.2125012339827773
    - 0.0
    k_quad: 0.035183952440406
    k_lin: -0.039448272120805095
    command_limit: 13.0
    k_quad_reverse: 0.0122895845331347
    k_lin_reverse: 0.154662260298756
  - name: th2
    position:
    - 0.26029433788425865
    - -0.6988177736289084
    - 0.0
    direction:
    - 0.9371038453288623
    - 0.349050688396198
    - 0.0
    k_quad: 0.028697537370355387
    k_lin: 0.08398646914052746
    command_limit: 13.0
    k_quad_reverse: 0.014157656834913943
    k_lin_reverse: 0.059796823501435746
  - name: th3
    position:
    - -1.067445752494446
    - -0.20079923637170463
    - -0.0
    direction:
    - -0.18486942137840837
    - 0.9827630930388119
    - 0.0
    k_quad: -0.04655058162091632
    k_lin: 0.12792732619916636
    command_limit: 13.0
    k_quad_reverse: -0.02099173598886467
    k_lin_reverse: -0.057560887889578305
  source: 'auvjax.identify (defaults, sysid.name=dagon_asymmetric) on ../shared/data/dagon/dagon_runs.csv:
    fit runs 1-4, early stopping on run 5, evaluated on run 6 (experiments/results/sysid/)'
experiment_name: hundred_classes
num_classes: null
noise: both
skip_completed: true
distributed:
  enabled: false
  coordinator_address: null
  num_processes: null
  process_id: null
