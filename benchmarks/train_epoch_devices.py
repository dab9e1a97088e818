"""How many host devices to train on: epoch time and page faults of ``train_network``.

    python benchmarks/train_epoch_devices.py --length 100 200 --devices 1 2 4 \
        --json benchmarks/results/train_epoch_devices.json

For each series length and each forced host-device count (one process each, since XLA fixes the
device count when it starts), the gate (``--model``, the Light LSTM by default) trains 2 epochs
of 100 classes on random windows (``--samples`` window-samples an epoch, so every length does
the same work; batch 128). Reported: the second epoch's seconds (the first compiles) and the
minor page faults of the whole process per training step. XLA:CPU allocates each step's
temporaries as one buffer per device; glibc serves a buffer above its 32 MB mmap-threshold cap
with a fresh ``mmap``, whose pages fault in again at every step.

``--processes 2`` adds rows for one job of that many processes of one device each, joined
through ``auvjax.distributed`` on this machine (gloo all-reduces between processes), to set
beside the one-process row with as many host devices: the same global batch split the same way,
so the difference is the cost of going through processes rather than threads.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
from pathlib import Path


def worker(length: int, windows: int, batch: int, model: str, join: list[int] | None = None) -> dict:
    if join:  # port, number of processes, this process's id
        from auvjax.distributed import init_distributed

        init_distributed(f"127.0.0.1:{join[0]}", join[1], join[2])
    import jax
    import numpy as np

    from auvjax.gate.models import build_model
    from auvjax.gate.train import TrainConfig, train_network

    rng = np.random.default_rng(0)
    X = rng.standard_normal((windows, length, 9)).astype(np.float32)
    y = rng.integers(0, 100, windows)
    cfg = TrainConfig(max_epochs=2, batch_size=batch, progress=False, patience=10)
    faults0 = resource.getrusage(resource.RUSAGE_SELF).ru_minflt
    _, hist = train_network(build_model(model, 100), X, y, X[:512], y[:512], cfg)
    faults = resource.getrusage(resource.RUSAGE_SELF).ru_minflt - faults0
    steps = 2 * (windows // batch)
    return {"model": model, "length": length, "devices": jax.device_count(), "processes": jax.process_count(),
            "windows": windows, "batch": batch,
            "epoch_s": hist.epoch_s[1], "first_epoch_s": hist.epoch_s[0], "minor_faults_per_step": faults / steps}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--length", type=int, nargs="+", default=[100, 200])
    ap.add_argument("--devices", type=int, nargs="+", default=[1, 2, 4])
    ap.add_argument("--samples", type=int, default=2_560_000, help="window-samples per epoch")
    ap.add_argument("--batch", type=int, default=128)
    ap.add_argument("--model", choices=("light_lstm", "lstm"), default="light_lstm")
    ap.add_argument("--json")
    ap.add_argument("--processes", type=int, nargs="+", default=[],
                    help="also one job of this many processes, one device each")
    ap.add_argument("--worker", nargs=2, type=int, help=argparse.SUPPRESS)
    ap.add_argument("--join", nargs=3, type=int, help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.worker:
        print(json.dumps(worker(*args.worker, args.batch, args.model, args.join)))
        return
    rows = []
    for length in args.length:
        cmd = [sys.executable, __file__, "--worker", str(length), str(args.samples // length),
               "--batch", str(args.batch), "--model", args.model]
        for n in args.devices:
            env = dict(os.environ, XLA_FLAGS=f"{os.environ.get('XLA_FLAGS', '')} "
                                             f"--xla_force_host_platform_device_count={n}")
            out = subprocess.run(cmd, env=env, capture_output=True, text=True, check=True)
            rows.append(json.loads(out.stdout.strip().splitlines()[-1]))
            print(f"l = {length:4d}  {n} device(s)  epoch {rows[-1]['epoch_s']:6.2f} s  "
                  f"{rows[-1]['minor_faults_per_step']:8.0f} page faults a step", flush=True)
        for n in args.processes:
            port = _free_port()
            procs = [subprocess.Popen(cmd + ["--join", str(port), str(n), str(k)], stdout=subprocess.PIPE,
                                      stderr=subprocess.DEVNULL, text=True) for k in range(n)]
            outs = [proc.communicate()[0] for proc in procs]
            if any(proc.returncode for proc in procs):
                raise SystemExit(f"a process of the {n}-process job failed (exit codes "
                                 f"{[proc.returncode for proc in procs]})")
            rows.append(json.loads(outs[0].strip().splitlines()[-1]))  # process 0's epoch times
            print(f"l = {length:4d}  {n} processes  epoch {rows[-1]['epoch_s']:6.2f} s  "
                  f"{rows[-1]['minor_faults_per_step']:8.0f} page faults a step (process 0)", flush=True)
    if args.json:
        from auvjax.provenance import made_by  # here: the workers import jax after their setup

        allocator = {k: os.environ.get(k) for k in ("LD_PRELOAD", "GLIBC_TUNABLES")}
        # the machine's devices are this parent process's; each row says how many its run had
        Path(args.json).write_text(json.dumps({**made_by(),
                                               "cpus": os.cpu_count(), "rows": rows, "allocator": allocator},
                                              indent=1))


def _free_port() -> int:
    import socket

    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        return sock.getsockname()[1]


if __name__ == "__main__":
    main()
