"""How many of a gate's errors fall between near-identical contexts ("twins").

    python experiments/context_twins.py RUN_DIR [RUN_DIR ...] [--within 0.05 0.1 0.2] [--out DIR]

The random contexts draw their damping and thruster factors from U[0.5, 3]; with 100 of them,
some pairs land a few percent apart in every factor. The distance between contexts i and j
is max over the six factors of |log(f_i / f_j)| (0.1: no factor differs by more than ~10%);
a broken thruster (factor 0) is taken as 1e-3, so it is far from every working one. For each
RUN_DIR (an ``auvjax.run`` output folder with ``results.json``), each model's test errors are
split by the distance between the true and the predicted context. The context factors come
from the dataset of the first run's config (the cached file, or generated again; every run must
have as many contexts). Writes ``twins.json`` and ``twins.md`` (default:
``experiments/results/context_twins/``).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from omegaconf import OmegaConf

from auvjax.config import load_data_config
from auvjax.generate import cached_dataset
from auvjax.vehicle import load_vehicle


def context_distance(damping_scale: np.ndarray, thruster_gain: np.ndarray) -> np.ndarray:
    """(C, C) max |log factor ratio| between contexts; +inf on the diagonal.

    damping_scale: (C, 3) surge/sway/yaw damping factors; thruster_gain: (C, n) thrust factors."""
    logf = np.log(np.maximum(np.concatenate([damping_scale, thruster_gain], axis=1), 1e-3))
    d = np.abs(logf[:, None] - logf[None]).max(-1)
    np.fill_diagonal(d, np.inf)
    return d


def error_split(confusion: np.ndarray, dist: np.ndarray, within: list[float]) -> dict[str, float]:
    """Test errors of a (C, C) confusion matrix (rows true), in all and between contexts closer than each bound."""
    off = np.asarray(confusion, float).copy()
    np.fill_diagonal(off, 0.0)
    total = float(confusion.sum())
    out = {"test_windows": int(total), "errors": int(off.sum()), "test_acc": 1.0 - off.sum() / total}
    for w in within:
        near = float(off[dist < w].sum())
        out[f"errors_within_{w:g}"] = int(near)
        # accuracy with those confusions forgiven: what is left to win outside the twins
        out[f"test_acc_twins_{w:g}_merged"] = 1.0 - (off.sum() - near) / total
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("runs", type=Path, nargs="+", help="auvjax.run output folders (with results.json)")
    ap.add_argument("--within", type=float, nargs="+", default=[0.05, 0.1, 0.2])
    ap.add_argument("--out", type=Path, default=Path("experiments/results/context_twins"))
    args = ap.parse_args()

    cfg = OmegaConf.load(args.runs[0] / ".hydra" / "config.yaml")
    ds, path, _ = cached_dataset(load_data_config(cfg.data),
                                 load_vehicle(OmegaConf.to_container(cfg.vehicle, resolve=True)), progress=False)
    dist = context_distance(np.asarray(ds.contexts["damping_scale"], float),
                            np.asarray(ds.contexts["thruster_gain"], float))
    nearest = dist.min(1)
    pairs = np.argwhere(np.triu(dist < 0.1))  # (i, j) with i < j, in order (the diagonal is inf)
    report = {
        "dataset": path.name, "num_contexts": len(dist),
        "contexts_with_a_twin": {f"{w:g}": int((nearest < w).sum()) for w in args.within},
        "pairs_within_0.1": [{"contexts": [int(i), int(j)], "distance": float(dist[i, j]),
                              "descriptions": [ds.descriptions[i], ds.descriptions[j]]} for i, j in pairs],
        "runs": {},
    }
    lines = ["| run | model | test acc | errors | " + " | ".join(f"errors within {w:g}" for w in args.within)
             + " | " + " | ".join(f"acc, pairs within {w:g} merged" for w in args.within) + " |",
             "|---" * (4 + 2 * len(args.within)) + "|"]
    for run in args.runs:
        res = json.loads((run / "results.json").read_text())
        if Path(res.get("dataset", path.name)).name != path.name:
            raise SystemExit(f"{run} was trained on {Path(res['dataset']).name}, not on {path.name}")
        for model, row in res["models"].items():
            cm = np.asarray(row["test_confusion_matrix"])
            if cm.shape != dist.shape:
                raise SystemExit(f"{run}: {model}'s confusion matrix is {cm.shape}, "
                                 f"the dataset has {len(dist)} contexts")
            split = error_split(cm, dist, args.within)
            report["runs"].setdefault(str(run), {})[model] = split
            lines.append(f"| {run} | {model} | {split['test_acc']:.4f} | {split['errors']} | "
                         + " | ".join(str(split[f"errors_within_{w:g}"]) for w in args.within) + " | "
                         + " | ".join(f"{split[f'test_acc_twins_{w:g}_merged']:.4f}" for w in args.within) + " |")
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "twins.json").write_text(json.dumps(report, indent=1))
    (args.out / "twins.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))
    print("contexts with a twin:", report["contexts_with_a_twin"])


if __name__ == "__main__":
    main()
