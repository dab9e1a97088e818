"""Collect a sweep: ``python -m auvjax.collect SWEEP_DIR [--out DIR]``.

Reads every ``results.json`` below SWEEP_DIR (the jobs of a Hydra multirun such as
``python -m auvjax.run -m experiment=ten_classes data.series_length=10,20,40 model=lstm,light_lstm``)
and writes, as Markdown, CSV and PNG:

* ``fig4_val_acc_vs_series_length.png`` — validation accuracy against series length,
  one line per class count, in one colour throughout (dashed: runs with overlapping training
  windows), one panel per model with a clean run (the paper's Fig. 4);
* ``table2`` — the best validation accuracy of each (classes, model) with its training
  accuracy and series length (Table II);
* ``table3`` — test accuracy without and with noise, at each condition's best
  validation series length (Table III);
* ``table4`` — 100 classes: test accuracy and training time (Table IV);
* ``fig_d100_test_acc_vs_series_length.png`` (for the sweep's largest class count) — the
  window-level methods' test accuracy at each series length, without and with noise (the run
  best on validation at that length, any training stride), zoomed to 0.90-1.00 with issue 8's
  0.99 drawn in; ``test_acc_vs_series_length.csv`` holds the points of every class count;
* ``comparison`` — every method, per-sample and window-level, against D3/D6/D10/D100
  without and with noise (test accuracy at the best validation series length), with
  fit time, prediction time per window and parameter count of its largest clean run.

Runs on other data than most of the runs used appear as methods of their own: another
vehicle (``vehicle.name``), e.g. ``residual (dagon_asymmetric)``, or other generation
settings (``data.period_hold_s``, ``data.duration_s``, ``data.seed``, ...; not the number of
contexts), e.g. ``light_lstm (period_hold_s=100.0)``. So do gates of the paper's layers
trained otherwise than by the paper: another readout, ``light_lstm (readout=mean)``, or a
teacher's targets, ``light_lstm (distilled from residual, weight 0.5)``; and so do ensembles
of several gates, ``light_lstm (ensemble of 3)``.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections import defaultdict
from pathlib import Path
from typing import Any

import yaml

from auvjax._cli import clean_errors
from auvjax.config import load_data_config
from auvjax.errors import ConfigError
from auvjax.files import write_csv_atomic, write_text_atomic
from auvjax.provenance import machine_label
from auvjax.windows import resolve_strides

# the paper's D10 numbers quoted in issue 4 (test accuracy without / with noise)
PAPER_D10_TEST = {("lstm", False): 0.949, ("light_lstm", False): 0.958,
                  ("lstm", True): 0.939, ("light_lstm", True): 0.936}


def _hydra_config(path: Path) -> dict[str, Any]:
    """The config an older ``results.json``'s job recorded in ``.hydra/config.yaml``
    (``noise=both`` writes into clean/ and noise/), or {}: where there is none, and, with a
    warning, where it is not a config a job could have run (unreadable, or refused: a later run
    in the same folder that was refused still rewrote it)."""
    for d in (path.parent, path.parent.parent):
        cfg = d / ".hydra" / "config.yaml"
        if cfg.exists():
            break
    else:
        return {}
    try:
        hydra = yaml.safe_load(cfg.read_text()) or {}
        if not isinstance(hydra, dict):
            raise ConfigError("not a mapping of config groups")
        for group in ("vehicle", "train"):
            if not isinstance(hydra.get(group) or {}, dict):
                raise ConfigError(f"its {group} is not a mapping")
        load_data_config(hydra.get("data") or {})
    except (OSError, UnicodeDecodeError, yaml.YAMLError, ConfigError) as exc:
        first = (str(exc).strip().splitlines() or [""])[0]
        print(f"auvjax.collect: warning: {path}: its job's {cfg.relative_to(path.parent.parent)} is not a config a "
              f"job ran ({first}); its row takes today's defaults for what results.json does not record",
              file=sys.stderr)
        return {}
    return hydra


def _train_stride(res: dict[str, Any], hydra: dict[str, Any]) -> int:
    """The training-window stride of a run: ``results.json``, else the job's Hydra config."""
    if res.get("stride"):
        return int(res["stride"])
    return resolve_strides(res["series_length"], (hydra.get("data") or {}).get("stride"))[0]


RESULT_KEYS = ("experiment", "num_classes", "series_length", "models")  # what every row reads


def _read_results(path: Path) -> dict[str, Any] | None:
    """A job's ``results.json``; None, with a warning naming it, for a file that is not one
    (damaged, or another tool's), so that one such file does not stop the whole collection."""
    try:
        res = json.loads(path.read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        print(f"auvjax.collect: warning: skipping {path}: not readable JSON ({exc})", file=sys.stderr)
        return None
    if isinstance(res, dict) and "conditions" in res:
        return res
    if not (isinstance(res, dict) and all(k in res for k in RESULT_KEYS) and isinstance(res["models"], dict)):
        print(f"auvjax.collect: warning: skipping {path}: not an auvjax.run results file (needs "
              f"{', '.join(RESULT_KEYS)})", file=sys.stderr)
        return None
    return res


def load_rows(sweep: Path) -> list[dict[str, Any]]:
    rows = []
    for path in sorted(sweep.rglob("results.json")):
        res = _read_results(path)
        if res is None:
            continue
        if "conditions" in res:  # noise=both: the per-condition files are read on their own
            continue
        noise = res.get("noise_std")
        noisy = bool(any(float(x) > 0 for x in noise)) if isinstance(noise, list) else float(noise or 0) > 0
        # results.json holds all a row reads since session 53 (its "generation"); an older one
        # lacks some of it (the vehicle, the data settings, the stride, defaults left out), which
        # its job's Hydra record has, where no later run in the same folder has overwritten it
        hydra = {} if "generation" in res else _hydra_config(path)
        stride = _train_stride(res, hydra)
        hydra_ema = (hydra.get("train") or {}).get("ema_decay")
        hydra_monitor = (hydra.get("train") or {}).get("monitor", "val_loss")
        generation = _generation(res, hydra)
        for model, r in res.get("models", {}).items():
            # another head on the same layers, or a teacher's targets, make another method, not
            # another try of the paper's
            label = model if r.get("readout", "last") == "last" else f"{model} (readout={r['readout']})"
            teacher = r.get("teacher") or {}
            if r.get("distill_weight"):
                name = teacher.get("teacher", "a teacher")
                label = f"{label} (distilled from {name}, weight {r['distill_weight']:g})"
            if r.get("members", 1) > 1:  # several gates as one
                label = f"{label} (ensemble of {r['members']})"
            # a distilled gate's fit is its teacher's and its own
            fit_s = r.get("train_time_s")
            if fit_s is not None and teacher.get("teacher_s") is not None:
                fit_s += teacher["teacher_s"]
            rows.append({"job": str(path.parent.relative_to(sweep)), "experiment": res["experiment"],
                         "num_classes": res["num_classes"], "series_length": res["series_length"],
                         "stride": stride, "noisy": noisy, "model": label, **{k: r.get(k) for k in
                         ("train_acc", "val_acc", "test_acc", "epochs",
                          "predict_time_per_window_s", "num_params")},
                         "train_time_s": fit_s, "teacher_s": teacher.get("teacher_s"),
                         "level": "sample" if r.get("per_sample", model in ("mlp", "svm", "rf")) else "window",
                         "resampled_noise": noisy and r.get("train_noise") == "resample",
                         "eval_windows_per_class": (r.get("eval_windows") or {}).get("per_class"),
                         # the weight average only the neural gates train with
                         "ema_decay": r.get("ema_decay", hydra_ema if model in ("lstm", "light_lstm") else None),
                         "monitor": r.get("monitor", hydra_monitor if model in ("lstm", "light_lstm") else None),
                         "clip_norm": r.get("clip_norm"),
                         "weight_decay": r.get("weight_decay"),
                         # the LSTM gates alone train on jittered windows
                         "train_jitter": res.get("train_jitter", 0) if model in ("lstm", "light_lstm") else 0,
                         "vehicle": res.get("vehicle", (hydra.get("vehicle") or {}).get("name")),
                         "machine": machine_label(res.get("machine")),  # a seed repeats only on its kind
                         "fitted_with": r.get("fitted_with"),  # its twin's fit made it (and timed it)
                         "generation": generation})
    return _name_other_datasets(rows)


def _generation(res: dict[str, Any], hydra: dict[str, Any]) -> str:
    """The run's data-generation settings (:meth:`DataConfig.generation_dict`: its
    ``results.json``'s, or for an older file its Hydra record's, with today's defaults for keys
    that config predates) as JSON, but for its number of contexts: context k depends only on
    (seed, k), so D3 is the first 3 contexts of D100."""
    settings = res.get("generation") or load_data_config(hydra.get("data") or {}).generation_dict()
    return json.dumps({k: v for k, v in settings.items() if k != "num_contexts"}, sort_keys=True)


def _label_minority(rows: list[dict[str, Any]], key: str, label) -> None:
    """Append ``label(row, usual)`` to the model of every row whose ``key`` is not the most common one."""
    counts: dict[Any, int] = defaultdict(int)
    for r in rows:
        counts[r[key]] += 1
    if len(counts) > 1:
        usual = max(counts, key=lambda v: (counts[v], v is not None))
        for r in rows:
            if r[key] not in (usual, None):
                r["model"] = f"{r['model']} ({label(r, usual)})"


def _name_other_datasets(rows: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """A run on other data than most runs of the sweep is another experiment, not another try
    of the same method, so that no table cell chooses between two datasets. On another
    vehicle's data its model reads ``residual (dagon_asymmetric)``; on data simulated with
    other settings it names them, e.g. ``light_lstm (period_hold_s=100.0)``."""
    _label_minority(rows, "vehicle", lambda r, usual: r["vehicle"])

    def changed(r, usual):
        ours, theirs = json.loads(r["generation"]), json.loads(usual)
        return ", ".join(f"{k}={v}" for k, v in ours.items() if theirs[k] != v)
    _label_minority(rows, "generation", changed)
    return rows


def _write(out: Path, name: str, header: list[str], table: list[list[Any]], title: str, note: str = "") -> None:
    write_csv_atomic(out / f"{name}.csv", header, table)
    fmt = lambda v: f"{v:.3f}" if isinstance(v, float) else ("-" if v is None else str(v))  # noqa: E731
    md = [f"## {title}", "", "| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    md += ["| " + " | ".join(fmt(v) for v in row) + " |" for row in table]
    write_text_atomic(out / f"{name}.md", "\n".join(md) + "\n" + (f"\n{note}\n" if note else ""))


def _length_label(r: dict[str, Any] | None) -> str:
    """``100``, or ``100 s10`` for windows of 100 trained with stride 10 (``100 s10 rn``: and
    with a fresh noise draw every batch)."""
    if r is None:
        return "-"
    return (str(r["series_length"]) + (f" s{r['stride']}" if r["stride"] != r["series_length"] else "")
            + (" rn" if r.get("resampled_noise") else ""))


def best_by(rows, keys):
    """The run of best validation accuracy for every value of ``keys``; on a tie, the first
    by job path (rows come in path order). :func:`val_ties` lists the ties."""
    best: dict[tuple, dict] = {}
    for r in rows:
        k = tuple(r[x] for x in keys)
        if r["val_acc"] is not None and (k not in best or r["val_acc"] > best[k]["val_acc"]):
            best[k] = r
    return best


def val_ties(rows, keys, best: dict[tuple, dict]) -> dict[tuple, list[dict]]:
    """The groups of ``keys`` whose best validation accuracy (``best``, from :func:`best_by`)
    several runs share (all of them, path order). A val-loss tie-break would not be fair across
    series lengths: a longer window gives more confident probabilities for the same decisions."""
    ties = {k: [r for r in rows if tuple(r[x] for x in keys) == k and r["val_acc"] == b["val_acc"]]
            for k, b in best.items()}
    return {k: v for k, v in ties.items() if len(v) > 1}


def collect(sweep: Path, out: Path) -> dict[str, Path]:
    rows = load_rows(sweep)
    if not rows:
        raise SystemExit(f"auvjax.collect: no auvjax.run results.json below {sweep}")
    out.mkdir(parents=True, exist_ok=True)
    written = {}

    clean = [r for r in rows if not r["noisy"]]
    t2 = best_by(clean or rows, ("num_classes", "model"))
    _write(out, "table2", ["classes", "model", "series length", "train stride", "best val acc", "train acc"],
           [[k[0], k[1], r["series_length"], r["stride"], r["val_acc"], r["train_acc"]]
            for k, r in sorted(t2.items())],
           "Table II: best validation accuracy (and its training accuracy)")
    written["table2"] = out / "table2.md"

    best_cond = best_by(rows, ("num_classes", "model", "noisy"))
    t3 = []
    for k in sorted({(c, m) for c, m, _ in best_cond}):
        a, b = best_cond.get(k + (False,)), best_cond.get(k + (True,))
        paper = (PAPER_D10_TEST.get((k[1], False)), PAPER_D10_TEST.get((k[1], True))) if k[0] == 10 else (None, None)
        t3.append([k[0], k[1], a and a["test_acc"], b and b["test_acc"], paper[0], paper[1],
                   f"{_length_label(a)}/{_length_label(b)}"])
    _write(out, "table3", ["classes", "model", "test acc (no noise)", "test acc (noise)",
                           "paper (no noise)", "paper (noise)", "length (stride) no noise / noise"], t3,
           "Table III: test accuracy without and with noise (best validation series length)")
    written["table3"] = out / "table3.md"

    t4 = [[r["model"], r["series_length"], r["stride"], r["noisy"], r["test_acc"], r["train_time_s"], r["epochs"]]
          for r in best_cond.values() if r["num_classes"] == 100]
    _write(out, "table4", ["model", "series length", "train stride", "noise", "test acc", "train time (s)",
                           "epochs"], t4,
           "Table IV: 100 classes, test accuracy and training time")
    written["table4"] = out / "table4.md"

    written["comparison"] = comparison_table(rows, out)

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.lines import Line2D

    plotted = clean or rows  # a panel for each model with a point to draw
    models = sorted({r["model"] for r in plotted if r["val_acc"] is not None}) or sorted({r["model"] for r in rows})
    ncols = min(4, len(models))
    nrows = -(-len(models) // ncols)
    fig, axes = plt.subplots(nrows, ncols, figsize=(4.2 * ncols, 3.2 * nrows), squeeze=False, sharey=True)
    colors = {k: f"C{i}" for i, k in enumerate(sorted({r["num_classes"] for r in plotted}))}
    for ax in axes.flat[len(models):]:
        ax.set_visible(False)
    for ax, model in zip(axes.flat, models):
        # (classes, overlapping training windows?) -> length -> best val acc: the paper's protocol
        # (stride = l) and overlapping-window runs are different experiments, drawn apart
        lines: dict[tuple[int, bool], dict[int, float]] = defaultdict(dict)
        for r in plotted:
            if r["model"] == model and r["val_acc"] is not None:
                best = lines[(r["num_classes"], r["stride"] < r["series_length"])]
                best[r["series_length"]] = max(best.get(r["series_length"], 0.0), r["val_acc"])
        for (k, overlap) in sorted(lines):
            pts = sorted(lines[(k, overlap)].items())
            ax.plot([p[0] for p in pts], [p[1] for p in pts], "s--" if overlap else "o-", color=colors[k],
                    mfc="none" if overlap else colors[k])
        lengths = sorted({length for line in lines.values() for length in line})
        if len(lengths) <= 3:  # a point or two: ticks at them, not matplotlib's around them
            ax.set_xticks(lengths)
        ax.set_title(model), ax.set_xlabel("series length"), ax.grid(alpha=0.3)
    for row in axes:
        row[0].set_ylabel("validation accuracy")
    # one legend for all panels: a class count has one colour throughout
    handles = [Line2D([], [], color=c, marker="o", label=f"{k} classes") for k, c in colors.items()]
    handles.append(Line2D([], [], color="0.4", marker="s", mfc="none", ls="--",
                          label="overlapping training windows (stride < l)"))
    fig.legend(handles=handles, loc="upper center", ncol=len(handles), fontsize=8, frameon=False)
    fig.tight_layout(rect=(0, 0, 1, 1 - 0.35 / fig.get_figheight()))
    fig.savefig(out / "fig4_val_acc_vs_series_length.png", dpi=110)
    plt.close(fig)
    written["fig4"] = out / "fig4_val_acc_vs_series_length.png"
    written["by_length"] = accuracy_by_length(rows, out)
    cols = [k for k in rows[0] if k != "generation"]  # (another dataset's settings are in its model name)
    write_csv_atomic(out / "all_runs.csv", cols, ([r.get(k) for k in cols] for r in rows))
    return written


def accuracy_by_length(rows: list[dict[str, Any]], out: Path, floor: float = 0.9) -> Path:
    """Test accuracy against series length for the sweep's largest class count (D100 in the
    committed results), without and with noise: one line per window-level method whose best
    point reaches ``floor``, each point the run best on validation at that length (any training
    stride). Shows where longer windows stop paying. Every class count's points, every method's,
    go to ``test_acc_vs_series_length.csv``."""
    best = best_by([r for r in rows if r["level"] == "window"], ("num_classes", "noisy", "model", "series_length"))
    write_csv_atomic(out / "test_acc_vs_series_length.csv",
                     ["classes", "condition", "method", "series length", "train stride", "val acc", "test acc",
                      "job"],
                     [[k, "noise" if n else "clean", m, length, r["stride"], r["val_acc"], r["test_acc"], r["job"]]
                      for (k, n, m, length), r in sorted(best.items())])

    import matplotlib.pyplot as plt

    k = max(key[0] for key in best) if best else max(r["num_classes"] for r in rows)
    lines: dict[tuple[bool, str], list[tuple[int, float]]] = defaultdict(list)  # (noisy, method) -> points
    for (kk, n, m, length), r in sorted(best.items()):
        if kk == k and r["test_acc"] is not None:
            lines[(n, m)].append((length, r["test_acc"]))
    models = sorted({m for _, m in lines})
    colors = {m: f"C{i}" for i, m in enumerate(models)}
    fig, axes = plt.subplots(1, 2, figsize=(10, 3.8), sharey=True)
    for ax, noisy in zip(axes, (False, True)):
        lengths = set()
        for m in models:
            pts = lines.get((noisy, m))
            if pts and max(a for _, a in pts) >= floor:
                ax.plot(*zip(*pts), "o-", color=colors[m], label=m)
                lengths |= {p for p, _ in pts}
        ax.axhline(0.99, color="0.4", ls=":", lw=1, label="0.99 (issue 8)")
        ax.set_xticks(sorted(lengths) or [100])
        ax.set_ylim(floor, 1.002), ax.grid(alpha=0.3)
        ax.set_title(f"D{k}, {'noise' if noisy else 'no noise'}"), ax.set_xlabel("series length (samples)")
        ax.legend(fontsize=7, loc="lower right", framealpha=0.7)
    axes[0].set_ylabel("test accuracy")
    fig.suptitle(f"Window-level methods reaching {floor:.2f}: test accuracy of the best validation run "
                 "at each series length", fontsize=9)
    fig.tight_layout()
    path = out / f"fig_d{k}_test_acc_vs_series_length.png"
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


METHOD_ORDER = ("lstm", "light_lstm", "minirocket", "mlp", "mlp_window", "svm", "svm_window", "rf",
                "rf_window")


def comparison_table(rows: list[dict[str, Any]], out: Path) -> Path:
    """Issue 8's table: methods × (classes, noise), test accuracy at the best val length."""
    best = best_by(rows, ("model", "num_classes", "noisy"))
    classes = sorted({3, 6, 10, 100} | {r["num_classes"] for r in rows})
    cols = [(k, n) for k in classes for n in (False, True)]
    order = {m: i for i, m in enumerate(METHOD_ORDER)}
    table, shared_fits = [], []
    for model in sorted({r["model"] for r in rows}, key=lambda m: (order.get(m, len(order)), m)):
        mine = [r for r in best.values() if r["model"] == model]
        ref = max(mine, key=lambda r: (not r["noisy"], r["num_classes"]))
        if ref.get("fitted_with"):
            shared_fits.append(f"{model} ({ref['fitted_with']}'s fit)")
        pt = ref.get("predict_time_per_window_s")
        table.append([model, ref["level"]] + [best[(model,) + c]["test_acc"] if (model,) + c in best else None
                                              for c in cols]
                     + [ref["train_time_s"], None if pt is None else 1e3 * pt, ref["num_params"],
                        f"D{ref['num_classes']}{' noise' if ref['noisy'] else ''}"])
    header = (["method", "level"] + [f"D{k}{' noise' if n else ''}" for k, n in cols]
              + ["fit time (s)", "predict (ms/window)", "parameters", "timed on"])
    def cells(keep, detail=None) -> list[str]:
        """The sorted labels of the cells whose run passes ``keep``, each with ``(detail(run))``."""
        return sorted(f"{m} D{k}{' noise' if n else ''}" + ("" if detail is None else f" ({detail(r)})")
                      for (m, k, n), r in best.items() if keep(r))

    overlapping = cells(lambda r: r["stride"] != r["series_length"],
                        lambda r: f"l = {r['series_length']}, stride {r['stride']}")
    capped = cells(lambda r: r.get("eval_windows_per_class"), lambda r: f"{r['eval_windows_per_class']} a class")
    resampled = cells(lambda r: r.get("resampled_noise"))
    averaged = cells(lambda r: r.get("ema_decay") is not None, lambda r: r["ema_decay"])
    clipped = cells(lambda r: r.get("clip_norm") is not None, lambda r: r["clip_norm"])
    decayed = cells(lambda r: r.get("weight_decay"), lambda r: r["weight_decay"])
    jittered = cells(lambda r: r.get("train_jitter"), lambda r: f"0-{r['train_jitter']} samples")
    by_acc = cells(lambda r: r.get("monitor") == "val_acc")
    taught = cells(lambda r: r.get("teacher_s") is not None, lambda r: f"{r['teacher_s']:.0f} s")
    ties = [f"{m} D{k}{' noise' if n else ''} (val {tied[0]['val_acc']:.4f}: "
            + ", ".join(f"{r['job']} test {r['test_acc']:.3f}" for r in tied) + ")"
            for (m, k, n), tied in sorted(val_ties(rows, ("model", "num_classes", "noisy"), best).items())]
    note = []
    if overlapping:
        note.append(f"Trained on overlapping windows (stride < series length): {', '.join(overlapping)}.")
    if resampled:
        note.append("Trained on clean windows with a fresh noise draw every batch (data.train_noise=resample; "
                    f"val/test keep the fixed draw): {', '.join(resampled)}.")
    if averaged:
        note.append(f"Scored with Polyak-averaged weights (train.ema_decay): {', '.join(averaged)}.")
    if clipped:
        note.append(f"Trained with gradients clipped to a global norm (train.clip_norm): {', '.join(clipped)}.")
    if decayed:
        note.append(f"Trained with decoupled weight decay (AdamW, train.weight_decay): {', '.join(decayed)}.")
    if jittered:
        note.append("Trained on windows at a random offset from the stride grid, redrawn every step "
                    f"(data.train_jitter): {', '.join(jittered)}.")
    if by_acc:
        note.append("Early-stopped and kept at the most accurate validation epoch (train.monitor=val_acc): "
                    f"{', '.join(by_acc)}.")
    if shared_fits:
        note.append("Fit time of one fit that made a gate and its twin (auvjax.gate.fit_twins: the MLP's network, "
                    f"the forest grid's fits): {', '.join(shared_fits)}.")
    if taught:
        note.append("Fit time includes the distillation teacher's (its experts fitted and its temperature set, "
                    f"its probabilities of the training windows): {', '.join(taught)}.")
    if capped:
        note.append("Selected and scored on evenly spaced windows of each class only "
                    f"(eval_windows_per_class): {', '.join(capped)}.")
    if ties:
        note.append("Validation ties (the first job is shown): " + "; ".join(ties) + ".")
    machines = sorted({r["machine"] for r in best.values() if r.get("machine")})
    if len(machines) > 1:  # a seed repeats a run only on its own kind of machine
        kinds = [f"{label}: {', '.join(cells(lambda r, label=label: r.get('machine') == label))}"
                 for label in machines]
        unrecorded = cells(lambda r: not r.get("machine"))
        if unrecorded:
            kinds.append(f"not recorded: {', '.join(unrecorded)}")
        note.append("Made on more than one kind of machine: " + "; ".join(kinds) + ".")
    _write(out, "comparison", header, table,
           "Per-sample and window-level methods: test accuracy (best validation series length)",
           note="\n\n".join(note))
    return out / "comparison.md"


@clean_errors
def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(prog="python -m auvjax.collect", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("sweep_dir", type=Path)
    ap.add_argument("--out", type=Path, default=None, help="default: SWEEP_DIR/collected")
    args = ap.parse_args(argv)
    if not args.sweep_dir.is_dir():
        print(f"auvjax.collect: error: {args.sweep_dir} is not a directory", file=sys.stderr)
        raise SystemExit(2)
    written = collect(args.sweep_dir, args.out or args.sweep_dir / "collected")
    for name, path in written.items():
        print(f"{name}: {path}")


if __name__ == "__main__":
    main()
