"""Leave-one-run-out identification on the Dagon logs: how the fit does on each unseen run.

    python experiments/sysid_cross_validation.py [--data PATH] [--out DIR] [--steps N] [--set KEY=VALUE ...]

For every run k of the log, ``auvjax.sysid.identify`` fits on the other runs (the last
of them held out for early stopping, as in the default identification) and is scored on
run k, which it never sees. Each fold's 30-s free-simulation NRMSE (u, v, r) is recorded
for the diffrax simulation-error fit and its two baselines (the equation-error fit of the
same physical model, and unconstrained linear regression on the same features). Writes
``cv.json``, ``table.md`` and ``cv.png`` (default ``experiments/results/sysid_cv/``).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import time
from pathlib import Path

# As python -m auvjax.identify does (see there): equinox's checks of diffrax's inputs are host
# callbacks, and JAX keeps no program with one in its persistent compilation cache.
os.environ.setdefault("EQX_ON_ERROR", "nan")

import numpy as np
from omegaconf import OmegaConf

import auvjax
from auvjax.logs import load_log
from auvjax.sysid import DOF, SysIdConfig, identify
from auvjax.vehicle import CONF_DIR, load_vehicle

ROOT = CONF_DIR.parent
METHODS = {"simulation_error": "diffrax simulation-error fit", "equation_error": "equation-error fit",
           "linear_regression": "linear regression on φ(ν, n)"}
TARGET = 0.25  # issue 3: 30-s free-simulation NRMSE on an unseen run, each of u, v, r


def fold_scores(report: dict) -> dict[str, dict[str, float]]:
    return {"simulation_error": report["eval"]["nrmse_sim_30s"],
            "equation_error": report["equation_error"]["eval"]["nrmse_sim_30s"],
            "linear_regression": report["linear_regression"]["eval"]["nrmse_sim_30s"]}


def table(folds: list[dict]) -> str:
    lines = ["| held-out run | fit runs (val) | " + " | ".join(f"{v} u / v / r" for v in METHODS.values()) + " |",
             "|---|---|" + "---|" * len(METHODS)]
    for f in folds:
        cells = [" / ".join(f"{f['nrmse'][m][d]:.3f}" for d in DOF) for m in METHODS]
        lines.append(f"| {f['eval_run']} | {f['train_runs']} ({f['val_runs']}) | " + " | ".join(cells) + " |")
    means = [" / ".join(f"{np.mean([f['nrmse'][m][d] for f in folds]):.3f}" for d in DOF) for m in METHODS]
    lines.append("| mean | | " + " | ".join(means) + " |")
    return "\n".join(lines) + "\n"


def plot(folds: list[dict], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    runs = [f["eval_run"] for f in folds]
    fig, axes = plt.subplots(1, 3, figsize=(11, 3.4), sharey=True)
    width = 0.8 / len(METHODS)
    for i, d in enumerate(DOF):
        ax = axes[i]
        for j, (m, label) in enumerate(METHODS.items()):
            ax.bar(np.arange(len(runs)) + (j - 1) * width, [f["nrmse"][m][d] for f in folds], width,
                   label=label, color=f"C{j}")
        ax.axhline(TARGET, color="k", ls="--", lw=1, label=f"target {TARGET}")
        ax.set_xticks(np.arange(len(runs)), [str(r) for r in runs])
        ax.set_xlabel("held-out run")
        ax.set_title(d)
    axes[0].set_ylabel("30-s free-simulation NRMSE")
    axes[0].legend(fontsize=7)
    fig.suptitle("Dagon identification, leave one run out", fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--data", default=str(ROOT.parent / "shared/data/dagon/dagon_runs.csv"))
    ap.add_argument("--out", type=Path, default=ROOT / "experiments/results/sysid_cv")
    ap.add_argument("--steps", type=int, default=None, help="Adam steps (default: conf/sysid/default.yaml)")
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                    help="override a sysid config key, e.g. --set eq_weight=0.3 (repeatable)")
    args = ap.parse_args()
    auvjax.enable_compilation_cache()

    conf = OmegaConf.merge(OmegaConf.load(CONF_DIR / "sysid/default.yaml"), OmegaConf.from_dotlist(args.set))
    base = SysIdConfig(**OmegaConf.to_container(conf))
    base = dataclasses.replace(base, data=args.data, progress=False,
                               **({"steps": args.steps} if args.steps else {}))
    log = load_log(Path(args.data), sample_period_s=base.sample_period_s)
    prior = load_vehicle(base.prior)
    args.out.mkdir(parents=True, exist_ok=True)
    folds = []
    for k in log.run_ids:
        fit_runs = [r for r in log.run_ids if r != k]
        cfg = dataclasses.replace(base, fit_runs=fit_runs, eval_runs=[k])
        t0 = time.perf_counter()
        rep = identify(log, prior, cfg).report
        fold = {"eval_run": k, "train_runs": rep["runs"]["train"], "val_runs": rep["runs"]["val"],
                "command_lead_samples": rep["command_lead"]["samples"], "seconds": time.perf_counter() - t0,
                "nrmse": fold_scores(rep)}
        folds.append(fold)
        print(f"run {k}: " + "  ".join(f"{m} " + "/".join(f"{fold['nrmse'][m][d]:.3f}" for d in DOF)
                                       for m in METHODS) + f"  ({fold['seconds']:.0f} s)", flush=True)
        # written after every fold, so a killed run keeps the folds it finished
        (args.out / "cv.json").write_text(json.dumps(
            {"data": str(args.data), "target": TARGET, "folds": folds,
             "config": dataclasses.asdict(base) | {"fit_runs": "all but the held-out run"},
             "date": time.strftime("%Y-%m-%d")}, indent=1))
    (args.out / "table.md").write_text(table(folds))
    plot(folds, args.out / "cv.png")
    print(table(folds))


if __name__ == "__main__":
    main()
