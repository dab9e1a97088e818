"""Which epoch each early-stopping rule keeps, replayed on committed training histories.

    python experiments/stopping_rules.py [RESULTS_DIR] [--out DIR]

For every ``history_<model>.json`` of a neural gate under RESULTS_DIR (default
``experiments/results``), the issue's rule (``train.monitor=val_loss``: lowest validation
loss, patience 20) and ``train.monitor=val_acc`` (highest validation accuracy, the first of
equal ones, patience 20) are replayed on the recorded validation curves
(:func:`auvjax.gate.train.replay_early_stopping`). The plateau rule follows the loss under
either monitor, so the iterates, and hence the curves, are the same: the replay is what a run
with the other rule would have kept, up to the recorded epochs. Only validation numbers are
read, so this selects nothing on test. A run whose training ended before a rule would have
stopped it is marked "trains on". Writes ``stopping_rules.json`` and ``stopping_rules.md``
(default: ``experiments/results/stopping_rules/``).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from auvjax.files import write_text_atomic
from auvjax.gate.models import TEMPORAL
from auvjax.gate.train import History, TrainConfig, replay_early_stopping


def replay(path: Path, root: Path) -> dict:
    hist = History(**json.loads(path.read_text()))
    # a multirun job folder is named by its overrides: keep its number and first override
    run = "/".join(part.split(",")[0] for part in path.parent.relative_to(root).parts)
    row = {"run": run, "model": path.stem.removeprefix("history_"),
           "epochs": len(hist.epoch), "stopped": hist.stopped}
    for monitor in ("val_loss", "val_acc"):
        best, stop = replay_early_stopping(hist, TrainConfig(monitor=monitor))
        row[monitor] = {"best_epoch": best, "stop_epoch": stop, "val_acc": hist.val_acc[best - 1],
                        "val_loss": hist.val_loss[best - 1]}
    return row


def markdown(rows: list[dict]) -> str:
    def stop(r, m):
        s = r[m]["stop_epoch"]
        return "trains on" if s is None else str(s)

    lines = ["| run | model | epochs | val_loss rule: epoch (val acc), stop | val_acc rule: epoch (val acc), stop |",
             "|---|---|---|---|---|"]
    for r in rows:
        lines.append(f"| {r['run']} | {r['model']} | {r['epochs']} | {r['val_loss']['best_epoch']} "
                     f"({r['val_loss']['val_acc']:.4f}), {stop(r, 'val_loss')} | {r['val_acc']['best_epoch']} "
                     f"({r['val_acc']['val_acc']:.4f}), {stop(r, 'val_acc')} |")
    return "\n".join(lines) + "\n"


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("results", nargs="?", type=Path, default=Path("experiments/results"))
    ap.add_argument("--out", type=Path, default=Path("experiments/results/stopping_rules"))
    args = ap.parse_args(argv)
    paths = sorted(p for m in TEMPORAL for p in args.results.rglob(f"history_{m}.json"))
    if not paths:
        raise SystemExit(f"stopping_rules: no history_lstm.json or history_light_lstm.json under {args.results}")
    rows = [replay(p, args.results) for p in paths]
    args.out.mkdir(parents=True, exist_ok=True)
    write_text_atomic(args.out / "stopping_rules.json", json.dumps(rows, indent=1))
    write_text_atomic(args.out / "stopping_rules.md", markdown(rows))
    print(markdown(rows))


if __name__ == "__main__":
    main()
