"""Does a trained gate tell contexts apart by their dynamics, or by their thruster commands?

    python experiments/excitation_shortcut.py RUN_DIR [RUN_DIR ...] [--shift 1] [--models M ...] [--out DIR]

Every context of a dataset gets its own draw of excitation periods (U[20, 70] s, redrawn
every 1000 s), so the first 60% of each class, the training split, holds only a few dozen
period triples, and none of them occurs in another class. A gate can then learn "these
periods mean class c" instead of the class's dynamics: right on every training window,
useless on validation and test, whose periods it has never seen.

The check simulates every context k again with the commands of context π(k) = (k + shift)
mod K (the same vehicle, another context's excitation), cuts the same windows with the
same noise as the run, and lets the run's saved gates label them. On windows from the
training time range, a gate that reads the dynamics still says k; one that learned the
periods says π(k). On the validation and test time ranges no gate has seen either
excitation, so those rows show what is left of the accuracy with the commands swapped.

With fewer classes than contexts (``num_classes``), the last class takes the commands of a
context the gate was not trained on. Each RUN_DIR is an ``auvjax.run`` output folder with
``.hydra/config.yaml`` (or a ``noise=both`` condition folder of one) and the saved gates under
``gates/`` (a finished run keeps them). Writes ``shortcut.json`` and ``shortcut.md`` (default:
``experiments/results/excitation_shortcut/``).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
from omegaconf import OmegaConf

from auvjax.config import load_data_config
from auvjax.gate import load
from auvjax.generate import build_dataset, cached_dataset, data_excitations
from auvjax.run import condition_config
from auvjax.vehicle import load_vehicle, to_planar
from auvjax.windows import SPLITS, make_splits, resolve_strides


def swapped_excitation(data, num_thrusters: int, shift: int):
    """The contexts' excitations, context k given that of context (k + shift) mod K."""
    exc = data_excitations(data, num_thrusters)
    perm = (np.arange(data.num_contexts) + shift) % data.num_contexts
    return exc.replace(amplitude=exc.amplitude[perm], period=exc.period[perm], phase0=exc.phase0[perm]), perm


def run_config(run: Path):
    """The config a run folder was made with; a ``noise=both`` condition folder (``clean/``,
    ``noise/``) takes its job's config with that condition's noise."""
    if (run / ".hydra" / "config.yaml").exists():
        return OmegaConf.load(run / ".hydra" / "config.yaml")
    if run.name in ("clean", "noise") and (run.parent / ".hydra" / "config.yaml").exists():
        return condition_config(OmegaConf.load(run.parent / ".hydra" / "config.yaml"), run.name)
    raise SystemExit(f"{run}: no .hydra/config.yaml here or, for a condition folder, in its job's folder")


def label_shares(pred: np.ndarray, y: np.ndarray, source: np.ndarray) -> dict[str, float]:
    """Fractions of windows labelled with their vehicle's class, with their commands' class, or neither."""
    vehicle, commands = pred == y, pred == source[y]
    return {"windows": int(len(y)), "vehicle": float(vehicle.mean()), "commands": float(commands.mean()),
            "neither": float((~vehicle & ~commands).mean())}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("runs", type=Path, nargs="+", help="auvjax.run output folders (with gates/)")
    ap.add_argument("--shift", type=int, default=1, help="context k gets the commands of context k + shift")
    ap.add_argument("--models", nargs="+", help="only these of the runs' gates (default: every window-level gate)")
    ap.add_argument("--out", type=Path, default=Path("experiments/results/excitation_shortcut"))
    args = ap.parse_args()

    report, lines = {"shift": args.shift, "runs": {}}, [
        "| run | model | windows from | as drawn: accuracy | swapped: says its vehicle | says its commands | neither |",
        "|---|---|---|---|---|---|---|"]
    for run in args.runs:
        cfg = run_config(run)
        data = load_data_config(cfg.data)
        vehicle = load_vehicle(OmegaConf.to_container(cfg.vehicle, resolve=True))
        n = to_planar(vehicle).thrusters.num_thrusters
        K = int(cfg.get("num_classes") or data.num_contexts)  # as auvjax.run reads it
        if args.shift % data.num_contexts == 0:
            raise SystemExit("--shift must not be a multiple of the number of contexts")
        exc, perm = swapped_excitation(data, n, args.shift)
        window_args = dict(num_classes=K, features=data.features, series_length=data.series_length,
                           stride=resolve_strides(data.series_length, data.stride, data.eval_stride)[1],
                           noise_std=data.noise_std,
                           noise_seed=data.noise_seed)
        drawn, _, _ = cached_dataset(data, vehicle, progress=False)
        swapped = build_dataset(data, vehicle, progress=False, excitation=exc)
        as_drawn, as_swapped = make_splits(drawn, **window_args), make_splits(swapped, **window_args)
        for gate_dir in sorted((run / "gates").iterdir()):
            if gate_dir.name.endswith(".ckpt") or not (gate_dir / "gate.json").exists():
                continue
            gate = load(gate_dir)
            if not gate.temporal or (args.models and gate.model not in args.models):
                continue  # per-sample models label samples, not windows
            for split in SPLITS:
                acc = float((gate.predict(as_drawn[split].X) == as_drawn[split].y).mean())
                shares = label_shares(gate.predict(as_swapped[split].X), as_swapped[split].y, perm)
                report["runs"].setdefault(str(run), {}).setdefault(gate.model, {})[split] = {
                    "accuracy_as_drawn": acc, "swapped": shares}
                lines.append(f"| {run} | {gate.model} | {split} | {acc:.4f} | {shares['vehicle']:.4f} | "
                             f"{shares['commands']:.4f} | {shares['neither']:.4f} |")
                print(lines[-1], flush=True)
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "shortcut.json").write_text(json.dumps(report, indent=1))
    (args.out / "shortcut.md").write_text("\n".join(lines) + "\n")


if __name__ == "__main__":
    main()
