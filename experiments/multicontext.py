"""The multi-context forward model on held-out D10 (or D100) data, clean and noisy.

    python experiments/multicontext.py [--classes 10] [--gates-from RUN_DIR] [--fit-samples N]
        [--conditions clean noise] [--out DIR]

For each noise condition: the residual gate's experts (one planar model per context,
from 600 s of its training data, or ``--fit-samples``), gated by the residual gate and by the light LSTM
gate (the one ``python -m auvjax.monitor`` trains and caches; trained here if
missing), scored on consecutive test windows against the single nominal model and the
oracle (:mod:`auvjax.multimodel`). Writes ``results.json``, ``table.md`` and
``forward_model.png``.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import time
from pathlib import Path

import numpy as np
from hydra import compose, initialize_config_dir

from auvjax.config import load_data_config, structured
from auvjax.gate import fit, fit_or_load, load
from auvjax.gate.train import TrainConfig
from auvjax.generate import cached_dataset
from auvjax.monitor import gate_cache_dir
from auvjax.multimodel import VARIANTS, evaluate_forward_model
from auvjax.vehicle import CONF_DIR, load_vehicle
from auvjax.windows import make_splits


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--classes", type=int, default=10)
    ap.add_argument("--lstm", default="light_lstm", help="the neural gate (cached by auvjax.monitor)")
    ap.add_argument("--gates-from", type=Path, default=None,
                    help="an auvjax.run noise=both output folder: use its saved {clean,noise}/gates/LSTM")
    ap.add_argument("--fit-samples", type=int, default=None,
                    help="samples a context for the experts (default: the monitor config's residual.fit_samples)")
    ap.add_argument("--conditions", nargs="+", choices=("clean", "noise"), default=["clean", "noise"])
    ap.add_argument("--out", type=Path, default=None, help="default: experiments/results/multicontext[_dK]")
    args = ap.parse_args()
    if args.out is None:
        args.out = Path("experiments/results/multicontext" + ("" if args.classes == 10 else f"_d{args.classes}"))
    with initialize_config_dir(config_dir=str(CONF_DIR), version_base="1.3"):
        cfg = compose("monitor", overrides=[f"data.num_contexts={args.classes}", f"gate_model={args.lstm}"])
    data = load_data_config(cfg.data)
    train = structured(TrainConfig, cfg.train, "train")
    train.progress = False
    vehicle = load_vehicle("dagon")
    ds, _, _ = cached_dataset(data, vehicle, progress=False)
    args.out.mkdir(parents=True, exist_ok=True)
    fit_samples = args.fit_samples or int(cfg.residual.fit_samples)
    results = {"classes": args.classes, "fit_samples": fit_samples, "conditions": {}}
    for cond in args.conditions:
        noise = list(data.noise_condition_std) if cond == "noise" else 0.0
        sp = make_splits(ds, args.classes, data.features, data.series_length, noise_std=noise,
                         noise_seed=data.noise_seed)
        clean_test = make_splits(ds, args.classes, data.features, data.series_length)["test"]
        tr, va, te = sp["train"], sp["val"], sp["test"]
        t0 = time.perf_counter()
        residual = fit(tr.X, tr.y, va.X, va.y, model="residual", features=list(data.features),
                       fit_samples=fit_samples)
        gates = {"residual": residual}
        if args.gates_from is not None:
            gates[args.lstm], loaded = load(args.gates_from / cond / "gates" / args.lstm), True
        else:
            where = gate_cache_dir(data, vehicle, args.lstm, train, noise, {})
            gates[args.lstm], loaded = fit_or_load(where, tr.X, tr.y, va.X, va.y, model=args.lstm,
                                                   **dataclasses.asdict(train))
        print(f"{cond}: experts and gates ready in {time.perf_counter() - t0:.0f} s "
              f"({args.lstm} {'cached' if loaded else 'trained'})", flush=True)
        experts = residual.estimator.experts
        res = {}
        for name, gate in gates.items():
            res[name] = evaluate_forward_model(experts, gate.predict_proba(te.X), te.X, te.y, X_true=clean_test.X,
                                               dt=1.0 / data.sample_rate_hz)
        results["conditions"][cond] = res
    (args.out / "results.json").write_text(json.dumps(results, indent=1))

    lines = [f"# Multi-context forward model, D{args.classes} test windows (gate sees window j, model "
             "predicts window j+1)", "",
             "| condition | gate | gate acc | variant | ν̇ NRMSE (u, v, r) | 30 s sim NRMSE (u, v, r) | "
             "sim / oracle |", "|---|---|---|---|---|---|---|"]
    for cond, res in results["conditions"].items():
        for gname, r in res.items():
            for v in VARIANTS:
                a, s = r[v]["nrmse_accel"], r[v]["nrmse_sim"]
                ratio = r[v].get("sim_vs_oracle")
                lines.append(f"| {cond} | {gname} | {r['gate_accuracy']:.3f} | {v} | "
                             + ", ".join(f"{a[d]:.3f}" for d in a) + " | " + ", ".join(f"{s[d]:.3f}" for d in s)
                             + f" | {'-' if ratio is None else f'{ratio:.2f}'} |")
    (args.out / "table.md").write_text("\n".join(lines) + "\n")

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    conds = list(results["conditions"])
    fig, axes = plt.subplots(1, len(conds), figsize=(5.2 * len(conds), 3.4), squeeze=False, sharey=True)
    for ax, cond in zip(axes[0], conds):
        res = results["conditions"][cond]
        width = 0.8 / len(res)
        for i, (gname, r) in enumerate(res.items()):
            vals = [r[v]["nrmse_sim_mean"] for v in VARIANTS]
            ax.bar(np.arange(len(VARIANTS)) + i * width, vals, width, label=f"gate: {gname}")
        ax.set_xticks(np.arange(len(VARIANTS)) + 0.4 - width / 2, VARIANTS)
        ax.set_yscale("log"), ax.set_title(f"D{args.classes}, {cond}", fontsize=10), ax.grid(alpha=0.3, axis="y")
    axes[0, 0].set_ylabel("30 s simulation NRMSE (mean of u, v, r)")
    axes[0, 0].legend(fontsize=8)
    fig.tight_layout(), fig.savefig(args.out / "forward_model.png", dpi=110), plt.close(fig)
    print((args.out / "table.md").read_text())


if __name__ == "__main__":
    main()
