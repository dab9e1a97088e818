# Gate training (schema: auvjax.gate.train.TrainConfig).
max_epochs: 200
batch_size: 64
learning_rate: 1.0e-3
patience: 20          # early stopping: epochs without an improvement of min_delta in `monitor`
min_delta: 1.0e-4
lr_patience: 10       # reduce on plateau of the val loss ...
lr_factor: 0.9        # ... by this factor
seed: 0
resume: true          # continue from the orbax checkpoint in the output dir, if any
progress: true
eval_batch_size: 1024
devices: null          # data-parallel training over this many devices (null: all local devices; with distributed.enabled: all the processes' devices)
ema_decay: null       # validate and keep an exponential moving average of the weights (e.g. 0.999)
monitor: val_loss     # what early stopping and the kept weights follow: val_loss | val_acc (error rate)
clip_norm: null      # clip each step's gradient to this global L2 norm (e.g. 1.0; null: no clipping)
weight_decay: 0.0    # AdamW's decoupled decay of the weight matrices, per unit learning rate (e.g. 0.05; 0: plain Adam)
distill_weight: 0.0  # LSTM gates: weight of the physics-residual teacher's probabilities in the training targets (e.g. 0.5; 0: the labels)
