#!/usr/bin/env bash
# Reproduce the paper's Tables II-IV and Figs. 3-5 with auvjax. Run from the project root.
#
#   bash experiments/reproduce.sh quick   # the committed results (a day or more on a 2-core CPU, one step after
#                                         # another: the committed runs' recorded training times add up to 25 h)
#   bash experiments/reproduce.sh full    # the paper's full protocol (hours here; see README)
#
# A rerun repeats a committed run bit for bit only on the same kind of machine (CPU instruction set,
# usable cores, devices, XLA_FLAGS, library versions; README "One seed, one kind of machine"); each
# results.json made since session 45 records its own ("machine", "code", "dataset_made_by").
set -euo pipefail
mode=${1:-quick}
out=experiments/results
mkdir -p "$out"

# 1. Identification from the real Dagon logs (~3 min): the default model (asymmetric thrusters,
#    conf/vehicle/dagon_asymmetric.yaml) and the symmetric one (the model class of conf/vehicle/dagon.yaml,
#    the nominal context of the datasets below).
python -m auvjax.identify sysid.name=dagon_asymmetric hydra.run.dir="$out/sysid_run"
python -m auvjax.identify sysid.thrust_asymmetry=false hydra.run.dir="$out/sysid_symmetric_run"
#    Leave-one-run-out: fit on five runs, score on the sixth, for each run (~15 min each),
#    with the equation-error term as well, and the in-sample ceiling of the free regressor (~4 min).
python experiments/sysid_cross_validation.py --out "$out/sysid_cv"
python experiments/sysid_cross_validation.py --set eq_weight=0.1 --out "$out/sysid_cv_eq_weight_0.1"
python experiments/sysid_cross_validation.py --set thrust_asymmetry=false --out "$out/sysid_cv_symmetric"
#    ... and with 10-s training windows (session 19, ~5 min on the AMD EPYC; sysid_cv_session19 is the
#    default command above, run again on that machine)
python experiments/sysid_cross_validation.py --set window_s=10.0 --out "$out/sysid_cv_window_10s_session19"
python experiments/sysid_ceiling.py --out "$out/sysid_ceiling"
#    Bagging over the early-stopping run (~8 min), and a disturbance force estimated from the past
#    residual of the shipped fit (~1 min).
python experiments/sysid_bagging.py --out "$out/sysid_bagging"
#    The fit's path noise: the default fit at three more learning rates (~10 min on the 2.00 GHz Xeon;
#    0.02, the default, is sysid_xeon_session18).
for lr in 0.01 0.015 0.03; do
  python -m auvjax.identify sysid.name=dagon_asymmetric sysid.learning_rate=$lr hydra.run.dir="$out/sysid_lr_session18/lr_$lr"
done
python experiments/sysid_disturbance_observer.py --out "$out/sysid_disturbance_observer"

if [ "$mode" = quick ]; then
  # 2. D10, series length 100, both noise conditions, the two LSTM gates (Table III, Figs. 3 and 5).
  python -m auvjax.run experiment=ten_classes noise=both 'model=[lstm,light_lstm]' \
    train.batch_size=128 train.learning_rate=2e-3 train.max_epochs=80 hydra.run.dir="$out/ten_classes"
  # 3. Issue 8: the per-sample and window-level baselines and MiniRocket on the same windows (~50 min),
  #    and the Light LSTM with shorter, overlapping windows.
  python -m auvjax.run experiment=ten_classes noise=both \
    'model=[mlp,mlp_window,svm,svm_window,rf,rf_window,minirocket]' train.max_epochs=40 train.batch_size=256 \
    'model.rf.grid={n_estimators:[100],max_depth:[null,20]}' 'model.rf_window.grid={n_estimators:[100],max_depth:[null,20]}' \
    'model.svm_window.grid={C:[10.0,100.0],gamma:[scale,0.1]}' hydra.run.dir="$out/ten_classes_baselines"
  python -m auvjax.run experiment=ten_classes model=light_lstm noise=both data.series_length=20 data.stride=5 \
    train.batch_size=128 train.learning_rate=2e-3 train.max_epochs=150 hydra.run.dir="$out/ten_classes_light_lstm_l20_s5_e150"
  python -m auvjax.run -m experiment=ten_classes model=light_lstm data.series_length=20,50 \
    train.batch_size=128 train.learning_rate=2e-3 train.max_epochs=80 hydra.sweep.dir="$out/sweep_d10_light_lstm"
  #    Fig. 4: the Light LSTM over series lengths, the paper's protocol (stride = l), ~21 min
  python -m auvjax.run -m experiment=three_classes,six_classes model=light_lstm data.series_length=10,20,40,60,80,100,150 \
    train.batch_size=128 train.learning_rate=2e-3 train.max_epochs=80 hydra.sweep.dir="$out/sweep_d3_d6_light_lstm"
  python -m auvjax.run -m experiment=ten_classes model=light_lstm data.series_length=10,40,60,80,150 \
    train.batch_size=128 train.learning_rate=2e-3 train.max_epochs=80 hydra.sweep.dir="$out/sweep_d10_light_lstm_lengths"
  #    The l = 100 gates with overlapping training windows (stride 10 / 25), scored on the paper's
  #    non-overlapping val/test windows (~15 min and ~30 min per condition).
  python -m auvjax.run experiment=ten_classes model=light_lstm noise=both data.stride=10 data.eval_stride=100 \
    train.batch_size=128 train.learning_rate=2e-3 train.max_epochs=100 hydra.run.dir="$out/ten_classes_light_lstm_l100_s10"
  #    ... its noisy condition with gradients clipped to global norm 1 (session 31, tcmalloc)
  LD_PRELOAD=/usr/lib/x86_64-linux-gnu/libtcmalloc_minimal.so.4 python -m auvjax.run experiment=ten_classes \
    model=light_lstm data.stride=10 data.eval_stride=100 'data.noise_std=[0.01,0.01,0.02,0.01,0.01,0.02,0.2,0.2,0.2]' \
    train.batch_size=128 train.learning_rate=2e-3 train.max_epochs=100 train.clip_norm=1.0 \
    hydra.run.dir="$out/ten_classes_light_lstm_l100_s10_clip1/noise"
  for seed in 1 2; do  #    ... and seeds 1 and 2 of it (session 31, the two side by side, one core each)
    LD_PRELOAD=/usr/lib/x86_64-linux-gnu/libtcmalloc_minimal.so.4 python -m auvjax.run experiment=ten_classes \
      model=light_lstm data.stride=10 data.eval_stride=100 'data.noise_std=[0.01,0.01,0.02,0.01,0.01,0.02,0.2,0.2,0.2]' \
      train.seed=$seed train.batch_size=128 train.learning_rate=2e-3 train.max_epochs=100 train.clip_norm=1.0 \
      hydra.run.dir="$out/ten_classes_light_lstm_l100_s10_clip1_seed$seed/noise"
  done
  python -m auvjax.run experiment=ten_classes model=lstm data.stride=25 data.eval_stride=100 \
    'data.noise_std=[0.01,0.01,0.02,0.01,0.01,0.02,0.2,0.2,0.2]' train.batch_size=128 train.learning_rate=2e-3 \
    train.max_epochs=60 hydra.run.dir="$out/ten_classes_lstm_l100_s25/noise"
  python -m auvjax.run experiment=ten_classes model=lstm data.stride=25 data.eval_stride=100 \
    train.batch_size=128 train.learning_rate=2e-3 train.max_epochs=60 hydra.run.dir="$out/ten_classes_lstm_l100_s25/clean"
  #    The Light LSTM trained on a fresh noise draw every batch (session 13, ~15 min)
  python -m auvjax.run experiment=ten_classes model=light_lstm data.stride=10 data.eval_stride=100 \
    'data.noise_std=[0.01,0.01,0.02,0.01,0.01,0.02,0.2,0.2,0.2]' data.train_noise=resample train.batch_size=128 \
    train.learning_rate=2e-3 train.max_epochs=100 hydra.run.dir="$out/ten_classes_light_lstm_l100_s10_resample/noise"
  #    The LSTM with training stride 10 (session 12 clean, session 13 noise; ~1 h each)
  python -m auvjax.run experiment=ten_classes model=lstm data.stride=10 data.eval_stride=100 \
    train.batch_size=128 train.learning_rate=2e-3 train.max_epochs=40 hydra.run.dir="$out/ten_classes_lstm_l100_s10/clean"
  python -m auvjax.run experiment=ten_classes model=lstm data.stride=10 data.eval_stride=100 \
    'data.noise_std=[0.01,0.01,0.02,0.01,0.01,0.02,0.2,0.2,0.2]' train.batch_size=128 train.learning_rate=2e-3 \
    train.max_epochs=40 hydra.run.dir="$out/ten_classes_lstm_l100_s10/noise"
  #    ... resumed from its epoch-40 checkpoint to 60 epochs (session 13, ~35 min)
  mkdir -p "$out/ten_classes_lstm_l100_s10_e60/noise"
  cp -r "$out/ten_classes_lstm_l100_s10/noise/checkpoints" "$out/ten_classes_lstm_l100_s10_e60/noise/"
  python -m auvjax.run experiment=ten_classes model=lstm data.stride=10 data.eval_stride=100 \
    'data.noise_std=[0.01,0.01,0.02,0.01,0.01,0.02,0.2,0.2,0.2]' train.batch_size=128 train.learning_rate=2e-3 \
    train.max_epochs=60 hydra.run.dir="$out/ten_classes_lstm_l100_s10_e60/noise"
  #    ... and on to its early stop (session 15: 13 more epochs, stopped at epoch 73; 47 min sharing the cores)
  mkdir -p "$out/ten_classes_lstm_l100_s10_e100/noise"
  cp -r "$out/ten_classes_lstm_l100_s10_e60/noise/checkpoints" "$out/ten_classes_lstm_l100_s10_e100/noise/"
  python -m auvjax.run experiment=ten_classes model=lstm data.stride=10 data.eval_stride=100 \
    'data.noise_std=[0.01,0.01,0.02,0.01,0.01,0.02,0.2,0.2,0.2]' train.batch_size=128 train.learning_rate=2e-3 \
    train.max_epochs=100 hydra.run.dir="$out/ten_classes_lstm_l100_s10_e100/noise"
  #    A second seed of the noisy LSTM at stride 10 (session 19, ~72 min on the AMD EPYC; early stop at epoch 56)
  python -m auvjax.run experiment=ten_classes model=lstm data.stride=10 data.eval_stride=100 \
    'data.noise_std=[0.01,0.01,0.02,0.01,0.01,0.02,0.2,0.2,0.2]' train.seed=1 train.batch_size=128 train.learning_rate=2e-3 \
    train.max_epochs=60 hydra.run.dir="$out/ten_classes_lstm_l100_s10_seed1/noise"
  #    The noisy LSTM with longer windows, l = 200 at training stride 20 (session 23, 31 min on the AMD EPYC;
  #    early stop at epoch 38, best validation loss at epoch 18)
  python -m auvjax.run experiment=ten_classes model=lstm data.series_length=200 data.stride=20 data.eval_stride=200 \
    'data.noise_std=[0.01,0.01,0.02,0.01,0.01,0.02,0.2,0.2,0.2]' train.batch_size=128 train.learning_rate=2e-3 \
    train.max_epochs=50 hydra.run.dir="$out/ten_classes_lstm_l200_s20/noise"
  #    ... and at l = 100, stride 10 with Polyak-averaged weights (session 23, 38 min on the AMD EPYC;
  #    early stop at epoch 39, best validation loss at epoch 19)
  python -m auvjax.run experiment=ten_classes model=lstm data.stride=10 data.eval_stride=100 \
    'data.noise_std=[0.01,0.01,0.02,0.01,0.01,0.02,0.2,0.2,0.2]' train.batch_size=128 train.learning_rate=2e-3 \
    train.max_epochs=60 train.ema_decay=0.999 hydra.run.dir="$out/ten_classes_lstm_l100_s10_ema/noise"
  #    ... a third seed with averaged weights, early-stopped on validation accuracy (session 25, 52 min on the
  #    AMD EPYC; early stop at epoch 50, best epoch 30)
  python -m auvjax.run experiment=ten_classes model=lstm data.stride=10 data.eval_stride=100 \
    'data.noise_std=[0.01,0.01,0.02,0.01,0.01,0.02,0.2,0.2,0.2]' train.seed=2 train.batch_size=128 train.learning_rate=2e-3 \
    train.max_epochs=80 train.ema_decay=0.999 train.monitor=val_acc \
    hydra.run.dir="$out/ten_classes_lstm_l100_s10_seed2_ema_acc/noise"
  #    ... and seed 0 at half the learning rate, averaged and early-stopped on accuracy (session 25, 47 min;
  #    early stop at epoch 70, best epoch 50: it ties the selected run's validation accuracy)
  python -m auvjax.run experiment=ten_classes model=lstm data.stride=10 data.eval_stride=100 \
    'data.noise_std=[0.01,0.01,0.02,0.01,0.01,0.02,0.2,0.2,0.2]' train.batch_size=128 train.learning_rate=1e-3 \
    train.max_epochs=75 train.ema_decay=0.999 train.monitor=val_acc \
    hydra.run.dir="$out/ten_classes_lstm_l100_s10_lr1e-3_ema_acc/noise"
  #    ... and its seed 1 (session 26, 59 min on the AMD EPYC; early stop at epoch 67, best epoch 47)
  python -m auvjax.run experiment=ten_classes model=lstm data.stride=10 data.eval_stride=100 \
    'data.noise_std=[0.01,0.01,0.02,0.01,0.01,0.02,0.2,0.2,0.2]' train.seed=1 train.batch_size=128 \
    train.learning_rate=1e-3 train.max_epochs=80 train.ema_decay=0.999 train.monitor=val_acc \
    hydra.run.dir="$out/ten_classes_lstm_l100_s10_lr1e-3_seed1_ema_acc/noise"
  #    ... and its seed 3 (session 27, with tcmalloc: LD_PRELOAD=.../libtcmalloc_minimal.so.4)
  python -m auvjax.run experiment=ten_classes model=lstm data.stride=10 data.eval_stride=100 \
    'data.noise_std=[0.01,0.01,0.02,0.01,0.01,0.02,0.2,0.2,0.2]' train.seed=3 train.batch_size=128 \
    train.learning_rate=1e-3 train.max_epochs=80 train.ema_decay=0.999 train.monitor=val_acc \
    hydra.run.dir="$out/ten_classes_lstm_l100_s10_lr1e-3_seed3_ema_acc/noise"
  #    ... and its seed 4 (session 29, with tcmalloc)
  python -m auvjax.run experiment=ten_classes model=lstm data.stride=10 data.eval_stride=100 \
    'data.noise_std=[0.01,0.01,0.02,0.01,0.01,0.02,0.2,0.2,0.2]' train.seed=4 train.batch_size=128 \
    train.learning_rate=1e-3 train.max_epochs=80 train.ema_decay=0.999 train.monitor=val_acc \
    hydra.run.dir="$out/ten_classes_lstm_l100_s10_lr1e-3_seed4_ema_acc/noise"
  #    ... and its seed 5 (session 30, with tcmalloc)
  python -m auvjax.run experiment=ten_classes model=lstm data.stride=10 data.eval_stride=100 \
    'data.noise_std=[0.01,0.01,0.02,0.01,0.01,0.02,0.2,0.2,0.2]' train.seed=5 train.batch_size=128 \
    train.learning_rate=1e-3 train.max_epochs=80 train.ema_decay=0.999 train.monitor=val_acc \
    hydra.run.dir="$out/ten_classes_lstm_l100_s10_lr1e-3_seed5_ema_acc/noise"
  #    ... and seed 0 with AdamW's weight decay (session 33, with tcmalloc; 52 epochs, 68 min)
  python -m auvjax.run experiment=ten_classes model=lstm data.stride=10 data.eval_stride=100 \
    'data.noise_std=[0.01,0.01,0.02,0.01,0.01,0.02,0.2,0.2,0.2]' train.batch_size=128 \
    train.learning_rate=1e-3 train.max_epochs=70 train.ema_decay=0.999 train.monitor=val_acc train.weight_decay=0.05 \
    hydra.run.dir="$out/ten_classes_lstm_l100_s10_lr1e-3_wd0.05_ema_acc/noise"
  #    ... and seed 0 with its training windows jittered by 0-9 samples every step (session 34, tcmalloc; stopped
  #    at epoch 50 for the session's time, then scored by this command with the 50-epoch cap; 66 min)
  python -m auvjax.run experiment=ten_classes model=lstm data.stride=10 data.eval_stride=100 \
    'data.noise_std=[0.01,0.01,0.02,0.01,0.01,0.02,0.2,0.2,0.2]' train.batch_size=128 \
    train.learning_rate=1e-3 train.max_epochs=50 train.ema_decay=0.999 train.monitor=val_acc data.train_jitter=9 \
    hydra.run.dir="$out/ten_classes_lstm_l100_s10_lr1e-3_j9_ema_acc/noise"
  #    ... and the Light LSTM the same way (session 23, 16 min; to the 100-epoch cap, best epoch 98)
  python -m auvjax.run experiment=ten_classes model=light_lstm data.stride=10 data.eval_stride=100 \
    'data.noise_std=[0.01,0.01,0.02,0.01,0.01,0.02,0.2,0.2,0.2]' train.batch_size=128 train.learning_rate=2e-3 \
    train.max_epochs=100 train.ema_decay=0.999 hydra.run.dir="$out/ten_classes_light_lstm_l100_s10_ema/noise"
  #    Two more seeds of the noisy Light LSTM at stride 10 (session 13, ~13 min each)
  for seed in 1 2; do
      python -m auvjax.run experiment=ten_classes model=light_lstm data.stride=10 data.eval_stride=100 \
        'data.noise_std=[0.01,0.01,0.02,0.01,0.01,0.02,0.2,0.2,0.2]' train.seed=$seed train.batch_size=128 \
        train.learning_rate=2e-3 train.max_epochs=100 hydra.run.dir="$out/ten_classes_light_lstm_l100_s10_seed$seed/noise"
  done
  #    ... seeds 0, 1 and 2 of it as one job and one gate, an ensemble (session 42, tcmalloc, ~18 min)
  LD_PRELOAD=/usr/lib/x86_64-linux-gnu/libtcmalloc_minimal.so.4 python -m auvjax.run experiment=ten_classes \
    model=light_lstm data.stride=10 data.eval_stride=100 'data.noise_std=[0.01,0.01,0.02,0.01,0.01,0.02,0.2,0.2,0.2]' \
    model.light_lstm.members=3 train.batch_size=128 train.learning_rate=2e-3 train.max_epochs=100 \
    hydra.run.dir="$out/ten_classes_light_lstm_l100_s10_members3/noise"
  python -m auvjax.run experiment=ten_classes model=light_lstm data.stride=5 data.eval_stride=100 \
    'data.noise_std=[0.01,0.01,0.02,0.01,0.01,0.02,0.2,0.2,0.2]' train.batch_size=128 train.learning_rate=2e-3 \
    train.max_epochs=100 hydra.run.dir="$out/ten_classes_light_lstm_l100_s5/noise"
  #    A sweep point with half the learning rate (2 host devices: data-parallel, ~7 min)
  XLA_FLAGS=--xla_force_host_platform_device_count=2 python -m auvjax.run experiment=ten_classes model=light_lstm \
    data.stride=10 data.eval_stride=100 'data.noise_std=[0.01,0.01,0.02,0.01,0.01,0.02,0.2,0.2,0.2]' \
    train.batch_size=128 train.learning_rate=1e-3 train.max_epochs=150 \
    hydra.run.dir="$out/ten_classes_light_lstm_l100_s10_lr1e-3/noise"
  #    Longer windows, l = 200 (stride 10, scored on non-overlapping windows of 200; ~15 min)
  XLA_FLAGS=--xla_force_host_platform_device_count=2 python -m auvjax.run experiment=ten_classes model=light_lstm \
    data.series_length=200 data.stride=10 data.eval_stride=200 'data.noise_std=[0.01,0.01,0.02,0.01,0.01,0.02,0.2,0.2,0.2]' \
    train.batch_size=128 train.learning_rate=2e-3 train.max_epochs=100 hydra.run.dir="$out/ten_classes_light_lstm_l200_s10/noise"
  #    ... the same, early-stopped on validation accuracy (session 24, train.monitor=val_acc; ~35 min
  #    beside a D100 run)
  XLA_FLAGS=--xla_force_host_platform_device_count=2 python -m auvjax.run experiment=ten_classes model=light_lstm \
    data.series_length=200 data.stride=10 data.eval_stride=200 'data.noise_std=[0.01,0.01,0.02,0.01,0.01,0.02,0.2,0.2,0.2]' \
    train.batch_size=128 train.learning_rate=2e-3 train.max_epochs=100 train.monitor=val_acc \
    hydra.run.dir="$out/ten_classes_light_lstm_l200_s10_acc/noise"
  #    D3 and D6 (Table III): every default method with the paper's windows (~25 and ~40 min), and the
  #    Light LSTM with stride-10 training windows.
  for e in three_classes six_classes; do
    python -m auvjax.run experiment=$e noise=both train.batch_size=128 train.learning_rate=2e-3 train.max_epochs=60 \
      'model.rf.grid={n_estimators:[100],max_depth:[null,20]}' 'model.rf_window.grid={n_estimators:[100],max_depth:[null,20]}' \
      'model.svm_window.grid={C:[10.0,100.0],gamma:[scale,0.1]}' hydra.run.dir="$out/$e"
    python -m auvjax.run experiment=$e model=light_lstm noise=both data.stride=10 data.eval_stride=100 \
      train.batch_size=128 train.learning_rate=2e-3 train.max_epochs=100 hydra.run.dir="$out/${e}_light_lstm_l100_s10"
  done
  # 4. Issue 6: the residual gate against the LSTMs (D10, D100), online detection, the forward model.
  python -m auvjax.run experiment=ten_classes 'model=[residual]' noise=both hydra.run.dir="$out/ten_classes_residual"
  python -m auvjax.run experiment=hundred_classes 'model=[residual,light_lstm]' noise=both \
    train.batch_size=128 train.learning_rate=2e-3 train.max_epochs=40 hydra.run.dir="$out/hundred_classes"
  python -m auvjax.run -m experiment=three_classes,six_classes 'model=[residual]' noise=both \
    model.residual.fit_samples=600,24000 hydra.sweep.dir="$out/d3_d6_residual"
  #    ... its experts fitted on more of each context's training split, and on longer windows (session 27)
  python -m auvjax.run -m experiment=hundred_classes 'model=[residual]' noise=both \
    model.residual.fit_samples=2400,6000,24000 hydra.sweep.dir="$out/hundred_classes_residual_fit_samples"
  python -m auvjax.run -m experiment=hundred_classes 'model=[residual]' noise=both model.residual.fit_samples=24000 \
    data.series_length=200,400 hydra.sweep.dir="$out/hundred_classes_residual_lengths"
  #    ... and on data simulated with the asymmetric thrusters, outside the experts' model class
  python -m auvjax.run -m experiment=hundred_classes vehicle=dagon_asymmetric 'model=[residual]' noise=both \
    model.residual.fit_samples=24000 data.series_length=100,400 hydra.sweep.dir="$out/hundred_classes_residual_mismatch"
  #    D100 baselines for the comparison table: MiniRocket (~16 min per condition; with 10% bootstrap
  #    samples a forest had not finished its first fit after 18 min, hence the 2% below) ...
  python -m auvjax.run experiment=hundred_classes 'model=[minirocket]' noise=both hydra.run.dir="$out/hundred_classes_baselines"
  #    ... and the per-sample and pooled forest and MLP (session 7, ~1 h): forests on 2% bootstrap samples
  #    (48,000 of the 2.4 M training samples a tree), the MLPs for at most 10 epochs at batch 1024. The
  #    100-class SVM was stopped after 13 min in its grid search (it predicts 6.4 M samples through 4,950
  #    pairwise classifiers for selection and evaluation), so the SVMs run below on fewer windows.
  python -m auvjax.run experiment=hundred_classes noise=both \
    'model=[rf,rf_window,mlp,mlp_window]' train.max_epochs=10 train.batch_size=1024 train.learning_rate=2e-3 \
    'model.rf.grid.n_estimators=[100]' '++model.rf.grid.max_samples=[0.02]' \
    'model.rf_window.grid.n_estimators=[100]' '++model.rf_window.grid.max_samples=[0.02]' \
    hydra.run.dir="$out/hundred_classes_sample_baselines"
  #    ... and the SVMs (session 9), selected and scored on 5 evenly spaced windows of each class
  #    (500 per split: every 100-class prediction runs through 4,950 pairwise classifiers).
  for cond in clean noise; do
    if [ $cond = clean ]; then ns=0.0; else ns='[0.01,0.01,0.02,0.01,0.01,0.02,0.2,0.2,0.2]'; fi
    python -m auvjax.run experiment=hundred_classes 'model=[svm,svm_window]' "data.noise_std=$ns" \
      'model.svm.grid={C:[10.0,100.0],gamma:[scale,0.1]}' 'model.svm_window.grid={C:[10.0,100.0],gamma:[scale,0.1]}' \
      model.svm.eval_windows_per_class=5 model.svm_window.eval_windows_per_class=5 \
      hydra.run.dir="$out/hundred_classes_svm/$cond"
  done
  #    The big LSTM on D100: 3 epochs only, to time what the full run needs (kept out of $out)
  python -m auvjax.run experiment=hundred_classes model=lstm train.max_epochs=3 \
    hydra.run.dir=experiments/timing/hundred_classes_lstm_3epochs
  #    ... and the paper's protocol to 40 epochs, as the Light LSTM's run above (session 20; ~80 min a condition)
  python -m auvjax.run experiment=hundred_classes model=lstm noise=both train.batch_size=128 \
    train.learning_rate=2e-3 train.max_epochs=40 hydra.run.dir="$out/hundred_classes_lstm"
  #    ... with noise, at training stride 25, averaged weights kept at the most accurate validation epoch
  #    (session 28, ~100 min with tcmalloc on one device: LD_PRELOAD=/usr/lib/x86_64-linux-gnu/libtcmalloc_minimal.so.4)
  python -m auvjax.run experiment=hundred_classes model=lstm data.stride=25 data.eval_stride=100 \
    'data.noise_std=[0.01,0.01,0.02,0.01,0.01,0.02,0.2,0.2,0.2]' train.batch_size=128 \
    train.learning_rate=2e-3 train.max_epochs=48 train.ema_decay=0.999 train.monitor=val_acc \
    hydra.run.dir="$out/hundred_classes_lstm_l100_s25_ema_acc/noise"
  #    ... and the same without noise (session 29, 90 min with tcmalloc on one device; early stop at 37, best 17)
  python -m auvjax.run experiment=hundred_classes model=lstm data.stride=25 data.eval_stride=100 \
    train.batch_size=128 train.learning_rate=2e-3 train.max_epochs=48 train.ema_decay=0.999 train.monitor=val_acc \
    hydra.run.dir="$out/hundred_classes_lstm_l100_s25_ema_acc/clean"
  #    ... with noise, on targets half the physics-residual gate's tempered probabilities (session 37, tcmalloc
  #    on one device, 216-331 s an epoch on a slowed host: stopped after epoch 24 and scored with the cap 24,
  #    past the label-trained run's best epoch 22)
  python -m auvjax.run experiment=hundred_classes model=lstm data.stride=25 data.eval_stride=100 \
    'data.noise_std=[0.01,0.01,0.02,0.01,0.01,0.02,0.2,0.2,0.2]' train.batch_size=128 \
    train.learning_rate=2e-3 train.max_epochs=24 train.ema_decay=0.999 train.monitor=val_acc \
    train.distill_weight=0.5 hydra.run.dir="$out/hundred_classes_lstm_l100_s25_distill0.5_ema_acc/noise"
  python -m auvjax.run experiment=hundred_classes model=light_lstm data.stride=25 data.eval_stride=100 \
    train.batch_size=128 train.learning_rate=2e-3 train.max_epochs=120 hydra.run.dir="$out/hundred_classes_light_lstm_l100_s25/clean"
  python -m auvjax.run experiment=hundred_classes model=light_lstm data.stride=25 data.eval_stride=100 \
    'data.noise_std=[0.01,0.01,0.02,0.01,0.01,0.02,0.2,0.2,0.2]' train.batch_size=128 train.learning_rate=2e-3 \
    train.max_epochs=120 hydra.run.dir="$out/hundred_classes_light_lstm_l100_s25/noise"
  #    ... the same with Polyak-averaged weights (session 23, 38 min on the AMD EPYC with 2 host devices;
  #    to the 120-epoch cap, best epoch 115)
  XLA_FLAGS=--xla_force_host_platform_device_count=2 python -m auvjax.run experiment=hundred_classes \
    model=light_lstm data.stride=25 data.eval_stride=100 'data.noise_std=[0.01,0.01,0.02,0.01,0.01,0.02,0.2,0.2,0.2]' \
    train.batch_size=128 train.learning_rate=2e-3 train.max_epochs=120 train.ema_decay=0.999 \
    hydra.run.dir="$out/hundred_classes_light_lstm_l100_s25_ema/noise"
  #    ... resumed from its epoch-120 checkpoint to a 160-epoch cap (session 23, ~8 min)
  mkdir -p "$out/hundred_classes_light_lstm_l100_s25_ema_e160/noise"
  cp -r "$out/hundred_classes_light_lstm_l100_s25_ema/noise/checkpoints" "$out/hundred_classes_light_lstm_l100_s25_ema_e160/noise/"
  XLA_FLAGS=--xla_force_host_platform_device_count=2 python -m auvjax.run experiment=hundred_classes \
    model=light_lstm data.stride=25 data.eval_stride=100 'data.noise_std=[0.01,0.01,0.02,0.01,0.01,0.02,0.2,0.2,0.2]' \
    train.batch_size=128 train.learning_rate=2e-3 train.max_epochs=160 train.ema_decay=0.999 \
    hydra.run.dir="$out/hundred_classes_light_lstm_l100_s25_ema_e160/noise"
  #    ... the same from scratch, early-stopped on validation accuracy (session 24, 75 min beside the
  #    l = 200 run; bit-identical to the run above through its epoch 143, then on to the 160-epoch cap)
  XLA_FLAGS=--xla_force_host_platform_device_count=2 python -m auvjax.run experiment=hundred_classes \
    model=light_lstm data.stride=25 data.eval_stride=100 'data.noise_std=[0.01,0.01,0.02,0.01,0.01,0.02,0.2,0.2,0.2]' \
    train.batch_size=128 train.learning_rate=2e-3 train.max_epochs=160 train.ema_decay=0.999 train.monitor=val_acc \
    hydra.run.dir="$out/hundred_classes_light_lstm_l100_s25_ema_acc/noise"
  #    ... and with AdamW's weight decay (session 33, tcmalloc, 120-epoch cap, 38 min)
  XLA_FLAGS=--xla_force_host_platform_device_count=2 python -m auvjax.run experiment=hundred_classes \
    model=light_lstm data.stride=25 data.eval_stride=100 'data.noise_std=[0.01,0.01,0.02,0.01,0.01,0.02,0.2,0.2,0.2]' \
    train.batch_size=128 train.learning_rate=2e-3 train.max_epochs=120 train.ema_decay=0.999 train.monitor=val_acc \
    train.weight_decay=0.05 hydra.run.dir="$out/hundred_classes_light_lstm_l100_s25_wd0.05_ema_acc/noise"
  #    ... and with its training windows jittered by 0-24 samples every step (session 34, tcmalloc, 120-epoch cap)
  XLA_FLAGS=--xla_force_host_platform_device_count=2 python -m auvjax.run experiment=hundred_classes \
    model=light_lstm data.stride=25 data.eval_stride=100 'data.noise_std=[0.01,0.01,0.02,0.01,0.01,0.02,0.2,0.2,0.2]' \
    train.batch_size=128 train.learning_rate=2e-3 train.max_epochs=120 train.ema_decay=0.999 train.monitor=val_acc \
    data.train_jitter=24 hydra.run.dir="$out/hundred_classes_light_lstm_l100_s25_j24_ema_acc/noise"
  #    ... and with the head on the mean of the hidden states over the window (session 35, tcmalloc, 120-epoch cap)
  XLA_FLAGS=--xla_force_host_platform_device_count=2 python -m auvjax.run experiment=hundred_classes \
    model=light_lstm model.light_lstm.readout=mean data.stride=25 data.eval_stride=100 \
    'data.noise_std=[0.01,0.01,0.02,0.01,0.01,0.02,0.2,0.2,0.2]' train.batch_size=128 train.learning_rate=2e-3 \
    train.max_epochs=120 train.ema_decay=0.999 train.monitor=val_acc \
    hydra.run.dir="$out/hundred_classes_light_lstm_l100_s25_mean_ema_acc/noise"
  #    The same at training stride 10 (session 14; data-parallel on the two cores)
  XLA_FLAGS=--xla_force_host_platform_device_count=2 python -m auvjax.run experiment=hundred_classes \
    model=light_lstm data.stride=10 data.eval_stride=100 train.batch_size=128 train.learning_rate=2e-3 \
    train.max_epochs=100 hydra.run.dir="$out/hundred_classes_light_lstm_l100_s10/clean"
  XLA_FLAGS=--xla_force_host_platform_device_count=2 python -m auvjax.run experiment=hundred_classes \
    model=light_lstm data.stride=10 data.eval_stride=100 'data.noise_std=[0.01,0.01,0.02,0.01,0.01,0.02,0.2,0.2,0.2]' \
    train.batch_size=128 train.learning_rate=2e-3 train.max_epochs=100 \
    hydra.run.dir="$out/hundred_classes_light_lstm_l100_s10/noise"
  #    Longer windows, l = 200 at training stride 20 (sessions 15-16: epochs 1-26 on 2 host devices,
  #    then 4, which are 1.5x faster at this length; a rerun resumes from the checkpoint)
  XLA_FLAGS=--xla_force_host_platform_device_count=4 python -m auvjax.run experiment=hundred_classes \
    model=light_lstm data.series_length=200 data.stride=20 data.eval_stride=200 train.batch_size=128 \
    train.learning_rate=2e-3 train.max_epochs=100 hydra.run.dir="$out/hundred_classes_light_lstm_l200_s20/clean"
  #    ... and with noise (session 16, ~45 min: on 2 host devices with tcmalloc, LD_PRELOAD=
  #    /usr/lib/x86_64-linux-gnu/libtcmalloc_minimal.so.4, the fastest setting at l = 200)
  XLA_FLAGS=--xla_force_host_platform_device_count=2 python -m auvjax.run experiment=hundred_classes \
    model=light_lstm data.series_length=200 data.stride=20 data.eval_stride=200 \
    'data.noise_std=[0.01,0.01,0.02,0.01,0.01,0.02,0.2,0.2,0.2]' train.batch_size=128 \
    train.learning_rate=2e-3 train.max_epochs=100 hydra.run.dir="$out/hundred_classes_light_lstm_l200_s20/noise"
  #    ... with averaged weights, early-stopped on validation accuracy (session 24, 4 host devices)
  XLA_FLAGS=--xla_force_host_platform_device_count=4 python -m auvjax.run experiment=hundred_classes \
    model=light_lstm data.series_length=200 data.stride=20 data.eval_stride=200 \
    'data.noise_std=[0.01,0.01,0.02,0.01,0.01,0.02,0.2,0.2,0.2]' train.batch_size=128 \
    train.learning_rate=2e-3 train.max_epochs=120 train.ema_decay=0.999 train.monitor=val_acc \
    hydra.run.dir="$out/hundred_classes_light_lstm_l200_s20_ema_acc/noise"
  #    ... and again with train.seed=1 and 2 (sessions 39 and 40, 2 host devices, tcmalloc; early stopping
  #    at epochs 117 and 106, best epochs 97 and 86), and seed 0 on 2 host devices (session 42; the
  #    4-device run above is another draw: the device count changes the gradient sums' rounding)
  for seed in 0 1 2; do
    LD_PRELOAD=/usr/lib/x86_64-linux-gnu/libtcmalloc_minimal.so.4 XLA_FLAGS=--xla_force_host_platform_device_count=2 \
    python -m auvjax.run experiment=hundred_classes \
      model=light_lstm data.series_length=200 data.stride=20 data.eval_stride=200 \
      'data.noise_std=[0.01,0.01,0.02,0.01,0.01,0.02,0.2,0.2,0.2]' train.seed=$seed train.batch_size=128 \
      train.learning_rate=2e-3 train.max_epochs=120 train.ema_decay=0.999 train.monitor=val_acc \
      hydra.run.dir="$out/hundred_classes_light_lstm_l200_s20_seed${seed}_ema_acc/noise"
  done
  #    ... with the training windows jittered by 0-19 samples (session 35, 2 host devices, tcmalloc, 90-epoch cap)
  XLA_FLAGS=--xla_force_host_platform_device_count=2 python -m auvjax.run experiment=hundred_classes \
    model=light_lstm data.series_length=200 data.stride=20 data.eval_stride=200 data.train_jitter=19 \
    'data.noise_std=[0.01,0.01,0.02,0.01,0.01,0.02,0.2,0.2,0.2]' train.batch_size=128 \
    train.learning_rate=2e-3 train.max_epochs=90 train.ema_decay=0.999 train.monitor=val_acc \
    hydra.run.dir="$out/hundred_classes_light_lstm_l200_s20_j19_ema_acc/noise"
  #    ... with the head on the mean of the hidden states and the training windows jittered by 0-19 samples
  #    (session 35, 2 host devices, tcmalloc; early stopping at epoch 51)
  XLA_FLAGS=--xla_force_host_platform_device_count=2 python -m auvjax.run experiment=hundred_classes \
    model=light_lstm model.light_lstm.readout=mean data.series_length=200 data.stride=20 data.eval_stride=200 \
    data.train_jitter=19 'data.noise_std=[0.01,0.01,0.02,0.01,0.01,0.02,0.2,0.2,0.2]' train.batch_size=128 \
    train.learning_rate=2e-3 train.max_epochs=100 train.ema_decay=0.999 train.monitor=val_acc \
    hydra.run.dir="$out/hundred_classes_light_lstm_l200_s20_j19_mean_ema_acc/noise"
  #    ... the selected l = 200 recipe trained on targets half the physics-residual teacher's tempered
  #    probabilities (session 36, train.distill_weight=0.5, 2 host devices, tcmalloc; early stopping at epoch 103)
  LD_PRELOAD=/usr/lib/x86_64-linux-gnu/libtcmalloc_minimal.so.4 XLA_FLAGS=--xla_force_host_platform_device_count=2 \
  python -m auvjax.run experiment=hundred_classes \
    model=light_lstm data.series_length=200 data.stride=20 data.eval_stride=200 \
    'data.noise_std=[0.01,0.01,0.02,0.01,0.01,0.02,0.2,0.2,0.2]' train.batch_size=128 \
    train.learning_rate=2e-3 train.max_epochs=120 train.ema_decay=0.999 train.monitor=val_acc \
    train.distill_weight=0.5 hydra.run.dir="$out/hundred_classes_light_lstm_l200_s20_distill0.5_ema_acc/noise"
  #    ... and on the teacher's probabilities alone, train.distill_weight=1.0 (session 38, 2 host devices,
  #    tcmalloc; early stopping at epoch 109, best epoch 89)
  LD_PRELOAD=/usr/lib/x86_64-linux-gnu/libtcmalloc_minimal.so.4 XLA_FLAGS=--xla_force_host_platform_device_count=2 \
  python -m auvjax.run experiment=hundred_classes \
    model=light_lstm data.series_length=200 data.stride=20 data.eval_stride=200 \
    'data.noise_std=[0.01,0.01,0.02,0.01,0.01,0.02,0.2,0.2,0.2]' train.batch_size=128 \
    train.learning_rate=2e-3 train.max_epochs=120 train.ema_decay=0.999 train.monitor=val_acc \
    train.distill_weight=1.0 hydra.run.dir="$out/hundred_classes_light_lstm_l200_s20_distill1_ema_acc/noise"
  #    ... and w = 0.5 again with train.seed=1 and 2 (sessions 38 and 40, 2 host devices, tcmalloc; early
  #    stopping at epochs 77 and 113, best epochs 57 and 93)
  for seed in 1 2; do
    LD_PRELOAD=/usr/lib/x86_64-linux-gnu/libtcmalloc_minimal.so.4 XLA_FLAGS=--xla_force_host_platform_device_count=2 \
    python -m auvjax.run experiment=hundred_classes \
      model=light_lstm data.series_length=200 data.stride=20 data.eval_stride=200 \
      'data.noise_std=[0.01,0.01,0.02,0.01,0.01,0.02,0.2,0.2,0.2]' train.seed=$seed train.batch_size=128 \
      train.learning_rate=2e-3 train.max_epochs=120 train.ema_decay=0.999 train.monitor=val_acc \
      train.distill_weight=0.5 hydra.run.dir="$out/hundred_classes_light_lstm_l200_s20_distill0.5_seed${seed}_ema_acc/noise"
  done
  #    ... and at l = 400, stride 40 (session 36, 2 host devices, tcmalloc; started with a 100-epoch cap, stopped
  #    at epoch 70 for the session's time and scored from its checkpoint with the cap set to 70, as here)
  LD_PRELOAD=/usr/lib/x86_64-linux-gnu/libtcmalloc_minimal.so.4 XLA_FLAGS=--xla_force_host_platform_device_count=2 \
  python -m auvjax.run experiment=hundred_classes \
    model=light_lstm data.series_length=400 data.stride=40 data.eval_stride=400 \
    'data.noise_std=[0.01,0.01,0.02,0.01,0.01,0.02,0.2,0.2,0.2]' train.batch_size=128 \
    train.learning_rate=2e-3 train.max_epochs=70 train.ema_decay=0.999 train.monitor=val_acc \
    train.distill_weight=0.5 hydra.run.dir="$out/hundred_classes_light_lstm_l400_s40_distill0.5_ema_acc/noise"
  #    ... and at l = 400, stride 40 (session 26, 8 host devices: at this length the fastest count,
  #    benchmarks/results/train_epoch_devices_l400_session26.json; a rerun resumes from the checkpoint;
  #    session 27 resumed it from the 120-epoch cap to 160, and early stopping fired at epoch 126)
  XLA_FLAGS=--xla_force_host_platform_device_count=8 python -m auvjax.run experiment=hundred_classes \
    model=light_lstm data.series_length=400 data.stride=40 data.eval_stride=400 \
    'data.noise_std=[0.01,0.01,0.02,0.01,0.01,0.02,0.2,0.2,0.2]' train.batch_size=128 \
    train.learning_rate=2e-3 train.max_epochs=160 train.ema_decay=0.999 train.monitor=val_acc \
    hydra.run.dir="$out/hundred_classes_light_lstm_l400_s40_ema_acc/noise"
  #    ... and at l = 800, stride 40 (session 27: epochs 1-14 on 8 host devices with glibc's malloc,
  #    the rest resumed on 2 with tcmalloc, 4x faster an epoch; see "How many host devices")
  LD_PRELOAD=/usr/lib/x86_64-linux-gnu/libtcmalloc_minimal.so.4 XLA_FLAGS=--xla_force_host_platform_device_count=2 \
    python -m auvjax.run experiment=hundred_classes \
    model=light_lstm data.series_length=800 data.stride=40 data.eval_stride=800 \
    'data.noise_std=[0.01,0.01,0.02,0.01,0.01,0.02,0.2,0.2,0.2]' train.batch_size=128 \
    train.learning_rate=2e-3 train.max_epochs=200 train.ema_decay=0.999 train.monitor=val_acc \
    hydra.run.dir="$out/hundred_classes_light_lstm_l800_s40_ema_acc/noise"
  #    ... and at l = 400 with batch 64 and gradients clipped to global norm 1 (session 31; the same
  #    run without clipping collapsed at epoch 14, experiments/results/stopped_session31/)
  LD_PRELOAD=/usr/lib/x86_64-linux-gnu/libtcmalloc_minimal.so.4 XLA_FLAGS=--xla_force_host_platform_device_count=2 \
    python -m auvjax.run experiment=hundred_classes \
    model=light_lstm data.series_length=400 data.stride=40 data.eval_stride=400 \
    'data.noise_std=[0.01,0.01,0.02,0.01,0.01,0.02,0.2,0.2,0.2]' train.batch_size=64 \
    train.learning_rate=2e-3 train.max_epochs=160 train.ema_decay=0.999 train.monitor=val_acc train.clip_norm=1.0 \
    hydra.run.dir="$out/hundred_classes_light_lstm_l400_s40_b64_clip1_ema_acc/noise"
  #    ... and the same with fresh training noise every batch (session 32)
  LD_PRELOAD=/usr/lib/x86_64-linux-gnu/libtcmalloc_minimal.so.4 XLA_FLAGS=--xla_force_host_platform_device_count=2 \
    python -m auvjax.run experiment=hundred_classes \
    model=light_lstm data.series_length=400 data.stride=40 data.eval_stride=400 \
    'data.noise_std=[0.01,0.01,0.02,0.01,0.01,0.02,0.2,0.2,0.2]' data.train_noise=resample train.batch_size=64 \
    train.learning_rate=2e-3 train.max_epochs=160 train.ema_decay=0.999 train.monitor=val_acc train.clip_norm=1.0 \
    hydra.run.dir="$out/hundred_classes_light_lstm_l400_s40_b64_clip1_resample_ema_acc/noise"
  python -m auvjax.monitor hydra.run.dir="$out/monitor"
  python -m auvjax.monitor stream_training.init_gate=$out/ten_classes_light_lstm_l100_s10/clean/gates/light_lstm \
    +stream_training.train.learning_rate=1e-3 'gate_training=[stream]' hydra.run.dir="$out/monitor_finetuned"
  python -m auvjax.monitor noise=true hydra.run.dir="$out/monitor_noise"
  python -m auvjax.monitor data.num_contexts=100 'gate_training=[]' hydra.run.dir="$out/monitor_d100_residual"
  python -m auvjax.monitor 'gate_training=[]' residual.fit_samples=24000 hydra.run.dir="$out/monitor_residual_fit24000"
  python -m auvjax.monitor 'gate_training=[]' noise=true residual.fit_samples=24000 \
    hydra.run.dir="$out/monitor_noise_residual_fit24000"
  #    the real Dagon runs through gates trained on the simulated contexts (session 56, ~2 min)
  bash experiments/dagon_replay.sh
  python -m auvjax.monitor data.num_contexts=100 'gate_training=[]' residual.fit_samples=24000 \
    hydra.run.dir="$out/monitor_d100_residual_fit24000"
  python -m auvjax.monitor data.num_contexts=100 'gate_training=[]' noise=true residual.fit_samples=24000 \
    hydra.run.dir="$out/monitor_d100_residual_noise_fit24000"
  python -m auvjax.monitor data.num_contexts=100 'gate_training=[stream]' \
    stream_training.init_gate=$out/hundred_classes_light_lstm_l100_s25/clean/gates/light_lstm \
    +stream_training.train.learning_rate=1e-3 hydra.run.dir="$out/monitor_d100_finetuned"
  python experiments/multicontext.py
  python experiments/multicontext.py --classes 100 --gates-from "$out/hundred_classes"
  python experiments/multicontext.py --gates-from "$out/ten_classes_light_lstm_l100_s10" \
    --out "$out/multicontext_light_lstm_s10"
  python experiments/multicontext.py --classes 100 --gates-from "$out/hundred_classes_light_lstm_l100_s25" \
    --out "$out/multicontext_d100_light_lstm_s25"
  python experiments/multicontext.py --classes 100 --fit-samples 24000 --conditions noise \
    --gates-from "$out/hundred_classes_light_lstm_l100_s25_ema_acc" --out "$out/multicontext_d100_fit24000"
  python -m auvjax.collect "$out" --out "$out/comparison"
  python experiments/context_twins.py "$out"/hundred_classes_light_lstm_l100_s{10,25}/{clean,noise} \
    "$out"/hundred_classes_light_lstm_l200_s20/{clean,noise} "$out"/hundred_classes/{clean,noise} \
    "$out"/hundred_classes_light_lstm_l200_s20_ema_acc/noise "$out"/hundred_classes_light_lstm_l100_s25_ema_acc/noise \
    "$out"/hundred_classes_light_lstm_l400_s40_ema_acc/noise \
    "$out/hundred_classes_residual_fit_samples/2_experiment=hundred_classes,model.residual.fit_samples=24000,model=[residual],noise=both/noise" \
    "$out/hundred_classes_residual_lengths/1_data.series_length=400,experiment=hundred_classes,model.residual.fit_samples=24000,model=[residual],noise=both/noise" \
    "$out"/hundred_classes_light_lstm_l800_s40_ema_acc/noise "$out"/hundred_classes_lstm_l100_s25_ema_acc/{clean,noise} \
    "$out"/hundred_classes_light_lstm_l400_s40_b64_clip1_ema_acc/noise \
    "$out"/hundred_classes_light_lstm_l400_s40_b64_clip1_resample_ema_acc/noise \
    "$out"/hundred_classes_light_lstm_l100_s25_wd0.05_ema_acc/noise \
    "$out"/hundred_classes_light_lstm_l100_s25_j24_ema_acc/noise \
    "$out"/hundred_classes_light_lstm_l100_s25_mean_ema_acc/noise \
    "$out"/hundred_classes_light_lstm_l200_s20_j19_mean_ema_acc/noise \
    "$out"/hundred_classes_light_lstm_l200_s20_j19_ema_acc/noise \
    "$out"/hundred_classes_light_lstm_l200_s20_distill0.5_ema_acc/noise \
    "$out"/hundred_classes_light_lstm_l200_s20_distill1_ema_acc/noise \
    "$out"/hundred_classes_light_lstm_l200_s20_distill0.5_seed1_ema_acc/noise \
    "$out"/hundred_classes_light_lstm_l200_s20_distill0.5_seed2_ema_acc/noise \
    "$out"/hundred_classes_light_lstm_l200_s20_seed{0,1,2}_ema_acc/noise \
    "$out"/hundred_classes_light_lstm_l400_s40_distill0.5_ema_acc/noise \
    "$out"/hundred_classes_lstm_l100_s25_distill0.5_ema_acc/noise --out "$out/context_twins"
  python experiments/stopping_rules.py "$out" --out "$out/stopping_rules"
  #    An ensemble of three D100-noise Light LSTM gates, and each pair of them (session 41; the gates of these runs)
  e="$out"/hundred_classes_light_lstm_l200_s20
  python experiments/gate_ensemble.py "${e}"_seed{1,2}_ema_acc/noise --out "$out/gate_ensemble/labels_seed1_seed2"
  python experiments/gate_ensemble.py "${e}"_seed1_ema_acc/noise "${e}"_distill0.5_seed2_ema_acc/noise \
    --out "$out/gate_ensemble/labels_seed1_distilled_seed2"
  python experiments/gate_ensemble.py "${e}"_seed2_ema_acc/noise "${e}"_distill0.5_seed2_ema_acc/noise \
    --out "$out/gate_ensemble/labels_seed2_distilled_seed2"
  python experiments/gate_ensemble.py "${e}"_seed{1,2}_ema_acc/noise "${e}"_distill0.5_seed2_ema_acc/noise \
    --out "$out/gate_ensemble/all_three"
  python experiments/gate_ensemble.py "${e}"_seed{0,1,2}_ema_acc/noise --out "$out/gate_ensemble/labels_seed0_seed1_seed2"
  #    Vehicle or commands? Each context simulated with the next context's excitation, labelled by saved gates
  #    (session 32; the three D10 jobs repeat configs of ten_classes_baselines and ten_classes_light_lstm_l100_s10)
  python -m auvjax.run experiment=ten_classes noise=both 'model=[rf_window,minirocket,residual]' \
    'model.rf_window.grid={n_estimators:[100],max_depth:[null,20]}' hydra.run.dir="$out/shortcut_d10_baselines"
  python -m auvjax.run experiment=ten_classes noise=both 'model=[mlp_window]' train.max_epochs=40 train.batch_size=256 \
    hydra.run.dir="$out/shortcut_d10_mlp_window"
  python -m auvjax.run experiment=ten_classes model=light_lstm noise=both data.stride=10 data.eval_stride=100 \
    train.batch_size=128 train.learning_rate=2e-3 train.max_epochs=100 hydra.run.dir="$out/shortcut_d10_light_lstm"
  #    ... and the noisy D10 Light LSTM on a dataset whose periods are redrawn every 100 s instead of 1000 s
  LD_PRELOAD=/usr/lib/x86_64-linux-gnu/libtcmalloc_minimal.so.4 python -m auvjax.run experiment=ten_classes \
    model=light_lstm 'data.noise_std=[0.01,0.01,0.02,0.01,0.01,0.02,0.2,0.2,0.2]' data.period_hold_s=100 \
    data.stride=10 data.eval_stride=100 train.batch_size=128 train.learning_rate=2e-3 train.max_epochs=100 \
    hydra.run.dir="$out/ten_classes_light_lstm_l100_s10_hold100/noise"
  (cd "$out" && python "$OLDPWD/experiments/excitation_shortcut.py" shortcut_d10_baselines/{clean,noise} \
    shortcut_d10_mlp_window/{clean,noise} shortcut_d10_light_lstm/{clean,noise} \
    hundred_classes_light_lstm_l400_s40_b64_clip1_resample_ema_acc/noise --out excitation_shortcut)
else
  # 2. Every class count with all its models and both noise conditions (Tables II-IV, Figs. 3 and 5).
  for e in three_classes six_classes ten_classes hundred_classes; do
    python -m auvjax.run experiment=$e noise=both hydra.run.dir="$out/$e"
  done
  # 3. The series-length sweep of Fig. 4 and Table II (joblib runs jobs in parallel).
  python -m auvjax.run -m experiment=three_classes,six_classes,ten_classes \
    data.series_length=10,20,40,60,80,100,150 model=lstm,light_lstm \
    hydra.sweep.dir="$out/sweep" hydra/launcher=joblib
  python -m auvjax.collect "$out/sweep"
fi
