"""Score an ensemble of trained gates: the mean of their log-probabilities, window by window.

    python experiments/gate_ensemble.py RUN_DIR RUN_DIR [...] [--model MODEL [MODEL ...]]
        [--gates GATE_DIR GATE_DIR ...] [--out DIR]

Each RUN_DIR is the output folder of one ``auvjax.run`` noise condition (``results.json``, and
``.hydra/`` as committed under ``experiments/results/``). ``--model`` names one model for all
runs (default ``light_lstm``) or one per run (a run may be named twice, with two of its models).
A member's gate is ``RUN_DIR/gates/MODEL`` unless ``--gates`` names one folder per run (the
committed results leave the gates out). All runs must share their evaluation windows: the same
dataset, window length, evaluation stride and noise. The val and test windows are made again
from the first run's config, and each gate's own accuracy on them must equal its
``results.json`` row (else the windows differ and the script stops). The ensemble's label is
the argmax of the mean log-probability (a geometric mean of the gates' probabilities, as
:class:`auvjax.gate.Ensemble` combines them); the arithmetic mean is reported beside it. Test errors are
split as in ``context_twins.py`` (between contexts within 0.1). Prediction time per window is
measured on the test windows in the same run, for each member and for ``Ensemble.predict``
(given for both rules). Writes ``ensemble.json`` and ``ensemble.md`` (default:
``experiments/results/gate_ensemble/``).

An ensemble of n gates has n times the parameters of one and runs n forward passes a window:
it is a different method from the single gates of the paper's tables, reported beside them,
not in them.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np
from omegaconf import OmegaConf

from auvjax.config import load_data_config
from auvjax.errors import GateError
from auvjax.gate import Ensemble, geometric_mean_proba, load, score_labels
from auvjax.generate import cached_dataset
from auvjax.vehicle import load_vehicle
from auvjax.windows import make_splits
from context_twins import context_distance, error_split

SAME = ("num_classes", "series_length", "eval_stride", "noise_std")  # what fixes the evaluation windows


def mean_proba(probas: list[np.ndarray]) -> np.ndarray:
    """The arithmetic mean (n, K) of the members' class probabilities, each (n, K)."""
    return np.mean(probas, 0)


def predict_time(gate, X: np.ndarray) -> float:
    """Seconds per window of ``gate.predict(X)``, after a warm-up call (compilation is not prediction)."""
    gate.predict(X)
    t0 = time.perf_counter()
    gate.predict(X)
    return (time.perf_counter() - t0) / len(X)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("runs", type=Path, nargs="+", help="auvjax.run output folders of one condition")
    ap.add_argument("--model", nargs="+", default=["light_lstm"], help="one model, or one per run")
    ap.add_argument("--gates", type=Path, nargs="+", help="the gate folder of each run (default RUN/gates/MODEL)")
    ap.add_argument("--out", type=Path, default=Path("experiments/results/gate_ensemble"))
    args = ap.parse_args()
    if len(args.runs) < 2:
        ap.error("an ensemble needs at least two runs")
    models = args.model * len(args.runs) if len(args.model) == 1 else args.model
    if len(models) != len(args.runs):
        ap.error(f"--model names {len(models)} models for {len(args.runs)} runs")
    gate_dirs = args.gates or [run / "gates" / m for run, m in zip(args.runs, models)]
    if len(gate_dirs) != len(args.runs):
        ap.error(f"--gates names {len(gate_dirs)} folders for {len(args.runs)} runs")
    results = [json.loads((run / "results.json").read_text()) for run in args.runs]
    for run, res, model in zip(args.runs, results, models):
        if model not in res["models"]:
            ap.error(f"{run}: no {model} in results.json")
        differ = [k for k in SAME if res[k] != results[0][k]] + (
            ["dataset"] if Path(res["dataset"]).name != Path(results[0]["dataset"]).name else [])
        if differ:
            ap.error(f"{run} is scored on other windows than {args.runs[0]} (differs in {differ})")

    cfg = OmegaConf.load(args.runs[0] / ".hydra" / "config.yaml")
    data = load_data_config(cfg.data)
    ds, path, _ = cached_dataset(data, load_vehicle(OmegaConf.to_container(cfg.vehicle, resolve=True)),
                                 progress=False)
    first = results[0]
    # the training windows are not scored: one per series length (the noise is drawn per series, not per window)
    splits = make_splits(ds, first["num_classes"], data.features, first["series_length"], first["series_length"],
                         eval_stride=first["eval_stride"], noise_std=first["noise_std"], noise_seed=data.noise_seed)
    va, te = splits["val"], splits["test"]
    k = first["num_classes"]
    dist = context_distance(np.asarray(ds.contexts["damping_scale"], float),
                            np.asarray(ds.contexts["thruster_gain"], float))[:k, :k]
    try:
        ensemble = Ensemble([load(gdir) for gdir in gate_dirs])
    except GateError as err:
        raise SystemExit(f"gate_ensemble.py: {err}") from None
    proba = {"val": [], "test": []}  # each member's, computed once for every rule
    members = []
    for run, res, gate, gdir, model in zip(args.runs, results, ensemble.gates, gate_dirs, models):
        row = res["models"][model]
        got = {}
        for split, s in (("val", va), ("test", te)):
            proba[split].append(gate.predict_proba(s.X))
            got[split] = score_labels(proba[split][-1].argmax(-1), s.y, k)
            if abs(got[split]["accuracy"] - row[f"{split}_acc"]) > 1e-9:
                raise SystemExit(f"{run}: its gate scores {got[split]['accuracy']:.5f} on the rebuilt {split} "
                                 f"windows, results.json says {row[f'{split}_acc']:.5f}: not the run's windows")
        errs = error_split(np.asarray(got["test"]["confusion_matrix"]), dist, [0.1])
        members.append({"run": str(run), "model": model, "gate": str(gdir), "val_acc": got["val"]["accuracy"],
                        "test_acc": got["test"]["accuracy"],
                        "test_errors": errs["errors"], "test_errors_within_0.1": errs["errors_within_0.1"],
                        "num_params": row["num_params"], "predict_time_per_window_s": predict_time(gate, te.X)})

    report = {"dataset": path.name, "members": members, "ensembles": {}}
    ensemble_time = predict_time(ensemble, te.X)  # Ensemble.predict: the geometric rule
    for rule, combine in (("mean log-probability", geometric_mean_proba), ("mean probability", mean_proba)):
        val_acc = score_labels(combine(proba["val"]).argmax(-1), va.y, k)["accuracy"]
        test = score_labels(combine(proba["test"]).argmax(-1), te.y, k)
        errs = error_split(np.asarray(test["confusion_matrix"]), dist, [0.1])
        report["ensembles"][rule] = {"val_acc": val_acc, "test_acc": test["accuracy"],
                                     "test_errors": errs["errors"],
                                     "test_errors_within_0.1": errs["errors_within_0.1"],
                                     "num_params": ensemble.num_params,
                                     "predict_time_per_window_s": ensemble_time}
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "ensemble.json").write_text(json.dumps(report, indent=1) + "\n")
    lines = ["| gate | val acc | test acc | test errors | params | predict time / window (ms) |",
             "|---|---|---|---|---|---|"]
    rows = [(f"{Path(m['run']).parent.name}/{Path(m['run']).name}, {m['model']}", m) for m in members]
    rows += [(f"ensemble, {rule}", e) for rule, e in report["ensembles"].items()]
    lines += [f"| {name} | {r['val_acc']:.5f} | {r['test_acc']:.5f} | {r['test_errors']} "
              f"({r['test_errors_within_0.1']} between twins within 0.1) | "
              f"{'-' if r['num_params'] is None else format(r['num_params'], ',')} | "
              f"{1e3 * r['predict_time_per_window_s']:.3f} |" for name, r in rows]
    (args.out / "ensemble.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
