"""Gate training throughput: auvjax (Flax + optax) against the same networks in PyTorch.

    python benchmarks/train_throughput.py --devices 2 --json benchmarks/results/train_throughput.json

Windows per second of a full training step (forward, backward, Adam update) for the
paper's LSTM and Light LSTM at batch 256 and series length 100 (9 features, 10 classes),
on the CPU, both frameworks in this one process. The PyTorch models use ``nn.LSTM`` and
``nn.Linear`` with the same layer sizes and dropout. ``--devices N [M ...]`` also times auvjax's
data-parallel step over N (and M ...) forced host devices (``--xla_force_host_platform_device_count``),
which split the same cores that PyTorch's intra-op threads use. ``--flip-remat`` also times
auvjax's one-device step with the other ``remat`` setting of the model (by default the Light
LSTM recomputes its cells' gates in the backward pass and the LSTM stores them), in the same
interleaved runs.
"""

from __future__ import annotations

import argparse
import json
import os
import time
from pathlib import Path

import _host_devices  # noqa: F401  (before jax: --devices N host devices)
import jax
import jax.numpy as jnp
import numpy as np
import optax

import auvjax  # noqa: F401
from auvjax.gate.models import build_model, count_params
from auvjax.gate.train import data_mesh, data_shardings, make_train_step
from auvjax.provenance import made_by

SIZES = {"lstm": ((128, 256), (512, 128)), "light_lstm": ((16, 32), (256,))}


def jax_runner(name, X, y, devices=1, remat=None):
    """A timer ``steps -> windows/s`` of auvjax's own training step (``make_train_step``),
    data-parallel over ``devices`` local devices when more than one, and the parameter count.
    ``remat`` overrides the model's default (recomputed or stored gates in the backward pass)."""
    model = build_model(name, 10, **({} if remat is None else {"remat": remat}))
    params = model.init(jax.random.key(0), X[:1])["params"]
    tx = optax.adam(1e-3)
    opt_state = tx.init(params)
    mesh = data_mesh(devices)
    step = make_train_step(model, tx, mesh)
    if mesh is not None:
        rep, bat = data_shardings(mesh)
        params, opt_state = jax.device_put((params, opt_state), rep)
        X, y = jax.device_put(X, bat), jax.device_put(y, bat)
    key = jax.random.key(1)
    state = [params, opt_state, 0]

    def run(steps):
        params, opt_state, i = state
        t0 = time.perf_counter()
        for i in range(i, i + steps):
            params, opt_state, *_ = step(params, opt_state, X, y, key, i)
        jax.block_until_ready(params)
        state[:] = params, opt_state, i + 1
        return steps * X.shape[0] / (time.perf_counter() - t0)

    run(2)  # compile, and warm up with the kind of key the loop passes
    return run, count_params(params)


def torch_runner(name, X, y):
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

    def run(steps):
        t0 = time.perf_counter()
        for _ in range(steps):
            step()
        return steps * X.shape[0] / (time.perf_counter() - t0)

    run(1)
    # torch's LSTM has two bias vectors per gate (b_ih, b_hh): report its own count
    return run, sum(p.numel() for p in net.parameters())


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--batch", type=int, default=256)
    ap.add_argument("--length", type=int, default=100)
    ap.add_argument("--steps", type=int, default=10, help="training steps per timed run")
    ap.add_argument("--repeats", type=int, default=3, help="timed runs of each, interleaved; the median counts")
    ap.add_argument("--devices", type=int, nargs="+", default=[1],
                    help="also time data-parallel training over this many (forced host) devices (one or more counts)")
    ap.add_argument("--models", nargs="+", choices=tuple(SIZES), default=["light_lstm", "lstm"])
    ap.add_argument("--flip-remat", action="store_true",
                    help="also time auvjax's one-device step with the other remat setting (recomputed / stored "
                         "LSTM gates in the backward pass), in the same interleaved runs")
    ap.add_argument("--json", type=Path, default=None)
    args = ap.parse_args()
    counts = sorted({1, *args.devices})
    if jax.local_device_count() < counts[-1]:
        ap.error(f"--devices {counts[-1]}: jax sees {jax.local_device_count()} device(s) (XLA_FLAGS set elsewhere?)")
    import torch

    rng = np.random.default_rng(0)
    X = rng.normal(size=(args.batch, args.length, 9)).astype(np.float32)
    y = rng.integers(0, 10, args.batch).astype(np.int64)
    cases = []
    for name in args.models:
        runners = {"torch": torch_runner(name, X, y)}
        for ndev in counts:
            runners[ndev] = jax_runner(name, jnp.asarray(X), jnp.asarray(y), ndev)
        remat = build_model(name, 10).remat
        if args.flip_remat:
            runners["flipped"] = jax_runner(name, jnp.asarray(X), jnp.asarray(y), 1, remat=not remat)
        # interleaved repeats, median of each: the machine is shared and its speed drifts
        rates = {k: [] for k in runners}
        for _ in range(args.repeats):
            for k, (run, _) in runners.items():
                rates[k].append(run(args.steps))
        t = float(np.median(rates["torch"]))
        for ndev in [*counts, "flipped"] if args.flip_remat else counts:
            j = float(np.median(rates[ndev]))
            flipped = ndev == "flipped"
            cases.append({"model": name, "batch": args.batch, "length": args.length,
                          "auvjax_devices": 1 if flipped else ndev, "remat": remat != flipped,
                          "auvjax_windows_per_s": j, "torch_windows_per_s": t, "ratio": j / t,
                          "auvjax_runs": rates[ndev], "torch_runs": rates["torch"],
                          "auvjax_params": runners[ndev][1], "torch_params": runners["torch"][1]})
            what = f"remat={remat != flipped}" if flipped else f"{ndev} device{'s' if ndev > 1 else ''}"
            print(f"{name:11s} auvjax ({what}) {j:9.1f} windows/s   "
                  f"torch {t:9.1f} windows/s   ratio {j / t:5.2f}", flush=True)
    result = {"cases": cases, "date": time.strftime("%Y-%m-%d"), **made_by()}
    result["machine"].update(torch=torch.__version__, torch_threads=torch.get_num_threads(),
                             # the memory allocator moves both frameworks' rates (README, "Memory allocator")
                             allocator={k: os.environ.get(k) for k in ("LD_PRELOAD", "GLIBC_TUNABLES")})
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(result, indent=1))


if __name__ == "__main__":
    main()
