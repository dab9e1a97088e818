"""Gate training throughput: auvjax (Flax + optax) against the same networks in PyTorch.

    python benchmarks/train_throughput.py --json benchmarks/results/train_throughput.json

Windows per second of a full training step (forward, backward, Adam update) for the
paper's LSTM and Light LSTM at batch 256 and series length 100 (9 features, 10 classes),
on the CPU, both frameworks in this one process. The PyTorch models use ``nn.LSTM`` and
``nn.Linear`` with the same layer sizes and dropout.
"""

from __future__ import annotations

import argparse
import json
import platform
import time
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import optax

import auvjax  # noqa: F401
from auvjax.gate.models import build_model, count_params

SIZES = {"lstm": ((128, 256), (512, 128)), "light_lstm": ((16, 32), (256,))}


def jax_rate(name, X, y, steps, unroll=1):
    model = build_model(name, 10, unroll=unroll)
    params = model.init(jax.random.key(0), X[:1])["params"]
    tx = optax.adam(1e-3)
    opt_state = tx.init(params)

    @jax.jit
    def step(params, opt_state, xb, yb, key):
        def loss(p):
            logits = model.apply({"params": p}, xb, train=True, rngs={"dropout": key})
            return optax.softmax_cross_entropy_with_integer_labels(logits, yb).mean()

        g = jax.grad(loss)(params)
        upd, opt_state = tx.update(g, opt_state, params)
        return optax.apply_updates(params, upd), opt_state

    key = jax.random.key(1)
    params, opt_state = step(params, opt_state, X, y, key)
    jax.block_until_ready(params)
    t0 = time.perf_counter()
    for i in range(steps):
        params, opt_state = step(params, opt_state, X, y, jax.random.fold_in(key, i))
    jax.block_until_ready(params)
    return steps * X.shape[0] / (time.perf_counter() - t0), count_params(params)


def torch_rate(name, X, y, steps):
    import torch
    from torch import nn

    hidden, dense = SIZES[name]

    class Net(nn.Module):
        def __init__(self):
            super().__init__()
            self.l1 = nn.LSTM(X.shape[-1], hidden[0], batch_first=True)
            self.l2 = nn.LSTM(hidden[0], hidden[1], batch_first=True)
            layers, width = [], hidden[1]
            for d in dense:
                layers += [nn.Linear(width, d), nn.ReLU(), nn.Dropout(0.5)]
                width = d
            self.head = nn.Sequential(*layers, nn.Linear(width, 10))

        def forward(self, x):
            h, _ = self.l1(x)
            h, _ = self.l2(h)
            return self.head(h[:, -1])

    torch.manual_seed(0)
    net = Net()
    opt = torch.optim.Adam(net.parameters(), lr=1e-3)
    xb, yb = torch.from_numpy(np.asarray(X)), torch.from_numpy(np.asarray(y))
    lossf = nn.CrossEntropyLoss()

    def step():
        opt.zero_grad()
        lossf(net(xb), yb).backward()
        opt.step()

    step()
    t0 = time.perf_counter()
    for _ in range(steps):
        step()
    # torch's LSTM has two bias vectors per gate (b_ih, b_hh): report its own count
    return steps * X.shape[0] / (time.perf_counter() - t0), sum(p.numel() for p in net.parameters())


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--batch", type=int, default=256)
    ap.add_argument("--length", type=int, default=100)
    ap.add_argument("--steps", type=int, default=10)
    ap.add_argument("--json", type=Path, default=None)
    args = ap.parse_args()
    import torch

    rng = np.random.default_rng(0)
    X = rng.normal(size=(args.batch, args.length, 9)).astype(np.float32)
    y = rng.integers(0, 10, args.batch).astype(np.int64)
    cases = []
    for name in ("light_lstm", "lstm"):
        j, jp = jax_rate(name, jnp.asarray(X), jnp.asarray(y), args.steps)
        t, tp = torch_rate(name, X, y, args.steps)
        cases.append({"model": name, "batch": args.batch, "length": args.length, "auvjax_windows_per_s": j,
                      "torch_windows_per_s": t, "ratio": j / t, "auvjax_params": jp, "torch_params": tp})
        print(f"{name:11s} auvjax {j:9.1f} windows/s   torch {t:9.1f} windows/s   ratio {j / t:5.2f}", flush=True)
    result = {"cases": cases, "date": time.strftime("%Y-%m-%d"),
              "machine": {"platform": platform.platform(), "jax": jax.__version__, "torch": torch.__version__,
                          "torch_threads": torch.get_num_threads(), "devices": [str(d) for d in jax.devices()]}}
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(result, indent=1))


if __name__ == "__main__":
    main()
