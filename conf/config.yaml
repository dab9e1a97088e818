# auvjax main config. Pick an experiment with `experiment=NAME`
# (smoke | three_classes | six_classes | ten_classes | hundred_classes).
defaults:
  - data: default
  - sysid: default
  - train: default
  - model: [lstm, light_lstm, mlp, svm, rf, mlp_window, svm_window, rf_window, minirocket]
  - vehicle: dagon
  - hydra: default
  - _self_
  - experiment: null

experiment_name: custom
num_classes: null   # classes used by the gates (D3, D6, ...); null: all contexts
noise: null         # both: run the clean and the noisy condition (data.noise_condition_std)
skip_completed: true   # rerun into the same folder: skip a completed job, reuse the gates of a killed one
distributed:          # one job over several processes (hosts): auvjax.distributed
  enabled: false      # true: join a multi-process JAX job; the gates train data-parallel on all its devices
  coordinator_address: null   # host:port of process 0 (null: from the cluster's environment, e.g. SLURM)
  num_processes: null
  process_id: null
  heartbeat_timeout_s: 100   # s before the others stop when a process stops answering (killed outright)
