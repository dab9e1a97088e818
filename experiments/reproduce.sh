#!/usr/bin/env bash
# Reproduce the paper's Tables II-IV and Figs. 3-5 with auvjax. Run from the project root.
#
#   bash experiments/reproduce.sh quick   # what fits this 2-core CPU in ~30 min (the committed results)
#   bash experiments/reproduce.sh full    # the paper's full protocol (hours here; see README)
set -euo pipefail
mode=${1:-quick}
out=experiments/results
mkdir -p "$out"

# 1. The simulator's nominal vehicle, identified from the real Dagon logs (~2.5 min).
python -m auvjax.identify hydra.run.dir="$out/sysid_run"

if [ "$mode" = quick ]; then
  # 2. D10, series length 100, both noise conditions, the two LSTM gates (Table III, Figs. 3 and 5).
  python -m auvjax.run experiment=ten_classes noise=both 'model=[lstm,light_lstm]' \
    train.batch_size=128 train.learning_rate=2e-3 train.max_epochs=80 hydra.run.dir="$out/ten_classes"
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
