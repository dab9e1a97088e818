"""The main job: ``python -m auvjax.run experiment=ten_classes [model=lstm] [noise=both]``.

Generates the experiment's dataset (or reuses the cached copy whose key matches the
generating config), cuts the windows, trains and evaluates every selected gate, and
writes to the Hydra output directory:

* ``results.json`` — ``{"experiment", "num_classes", "series_length", "noise_std",
  "models": {NAME: {"train_acc", "val_acc", "test_acc", "epochs", "train_time_s",
  "predict_time_per_window_s", "num_params", "per_sample", ...}}}`` plus ``"machine"`` and ``"code"``,
  what ran it (:func:`auvjax.provenance.made_by`: a seed repeats a result only on the same kind of
  machine), ``"dataset_made_by"``, the dataset file's own record, and ``"vehicle"`` (its name) and
  ``"generation"`` (the data's generation settings), what :mod:`auvjax.collect` groups runs by;
  and ``results.md``, the same as a table;
* ``history_<model>.json`` per neural model, ``gates/<model>/`` (saved gates);
* figures: ``val_accuracy.png`` (the paper's Fig. 3), ``confusion_<model>.png``,
  ``train_time.png`` (Fig. 5).

With ``noise=both`` the clean and the noisy conditions run one after the other in the
subfolders ``clean/`` and ``noise/``. ``data.train_noise=resample`` trains the neural
gates on clean windows with a fresh draw of the sensor noise every batch (val and test
keep the fixed draw; the other models train on the fixed draw), recorded as
``"train_noise"`` in ``results.json``.

A neural window-level gate's ``members: n`` (for example ``model.light_lstm.members=3``) trains
n gates with the seeds ``train.seed``, ``train.seed`` + 1, ... (member 0 is the gate the job
trains without it) and scores them as one :class:`~auvjax.gate.Ensemble` (mean log-probability):
one row with ``"members"`` and each member's scores under ``"member_scores"``, the members in
``gates/<model>/member_<k>/`` (each kept as soon as it is trained, so a killed job resumes
at the next), their histories in ``history_<model>_member<k>.json``.

``train.distill_weight=w`` > 0 first fits the physics-residual gate on the training split as a
teacher and trains the LSTM gates on targets mixed from the labels and its tempered
probabilities (:mod:`auvjax.gate.distill`); ``results.json`` records the ``teacher``.

A model's ``eval_windows_per_class: N`` (for example ``model.svm.eval_windows_per_class=5``)
selects its hyperparameters and scores every split on N evenly spaced windows of each
class (``auvjax.windows.spread_windows``), for predictors too slow to score them all
(the 100-class SVM); ``results.json`` records it under ``eval_windows``.

Rerunning a job into the same folder (``hydra.run.dir=``, or a sweep with the same
``hydra.sweep.dir=``) skips it when its ``results.json`` says it completed with the
same config, and says so; a job killed partway reuses the gates it had finished and
resumes the interrupted one from its checkpoint (``skip_completed=false`` redoes it).
``distributed.enabled=true`` (with ``distributed.coordinator_address``, ``num_processes``
and ``process_id``, or on SLURM from the environment) runs one job over several processes
(:mod:`auvjax.distributed`): the neural gates train data-parallel on the devices of all of
them; process 0 makes the dataset, fits the other models and writes the files. Every
process needs the same ``hydra.run.dir`` on shared storage.
Experiments: smoke, three_classes, six_classes, ten_classes, hundred_classes.
``python -m auvjax.run --help`` shows the config.
"""

from __future__ import annotations

import dataclasses
import functools
import hashlib
import json
import os
import shutil
import time
from pathlib import Path
from typing import Any

import hydra
import numpy as np
from omegaconf import DictConfig, OmegaConf

from auvjax._cli import (
    allocator_hint,
    check_writable,
    clean_errors,
    entry,
    existing_ancestor,
    log,
    output_dir,
)
from auvjax.config import DataConfig, check_settings, load_data_config, structured
from auvjax.distributed import (
    check_same_on_all,
    init_distributed,
    is_primary,
    label_process_logs,
    primary_alone,
)
from auvjax.errors import ConfigError, GateError
from auvjax.files import write_text_atomic
from auvjax.gate import (CHECKPOINTED, ENSEMBLE_FILE, MODELS, NEURAL, POOLED, TWINS, Ensemble, check_options,
                         evaluate_twins, fit, fit_twins, load, load_saved, scored_in_one_pass)
from auvjax.gate.baselines import warm_up_minirocket
from auvjax.gate.distill import residual_teacher
from auvjax.gate.models import TEMPORAL, build_model
from auvjax.gate.train import LATER_KEYS, TrainConfig
from auvjax.generate import cached_dataset, check_features, command_features, dataset_path, resolved_yaml
from auvjax.provenance import describe, machine_differences, made_by
from auvjax.vehicle import CONF_DIR, load_vehicle
from auvjax.windows import Split, make_splits, resolve_strides, spread_windows

NOISE_CONDITIONS = ("clean", "noise")
# config keys added after results were committed, with the default that reproduces what runs did
# before them: left out of the config hash at that default, so those results still count as completed
ADDED_KEYS = {("data", "train_noise"): "fixed", ("data", "eval_stride"): None, ("data", "train_jitter"): 0,
              **{("train", f.name): f.default for f in dataclasses.fields(TrainConfig) if f.name in LATER_KEYS},
              ("model", "svm", "eval_windows_per_class"): None, ("model", "svm_window", "eval_windows_per_class"): None,
              ("model", "lstm", "readout"): "last", ("model", "light_lstm", "readout"): "last",
              **{("model", m, "members"): 1 for m in ("lstm", "light_lstm", "mlp_window")},
              # (a default that equals stored gates' results bit for bit at most batch sizes: README)
              **{("model", m, "remat"): build_model(m, 2).remat for m in ("lstm", "light_lstm")}}
# the gates an ensemble (a model's ``members`` > 1) can be made of: trained by the optax loop, per window
ENSEMBLE_MODELS = ("lstm", "light_lstm", "mlp_window")
# keys that do not change what a job computes: where files go, progress output, the settings of
# another entry point (auvjax.identify's sysid group) and the vehicle's provenance text
UNHASHED_KEYS = (("data", "cache_dir"), ("data", "path"), ("train", "progress"), ("train", "resume"),
                 ("skip_completed",), ("sysid",), ("vehicle", "source"), ("vehicle", "notes"), ("distributed",))


def train_and_evaluate(cfg: DictConfig, workdir: Path) -> dict[str, Any]:
    """Everything the job does, for one noise condition, writing into ``workdir``."""
    check_settings(cfg)
    data: DataConfig = load_data_config(cfg.data)
    train_cfg: TrainConfig = structured(TrainConfig, cfg.train, "train")
    # a model runs when its config group option was selected (it carries its name); options
    # that an experiment sets for a model that is not selected do not enable it
    models = [k for k, v in cfg.model.items() if v is not None and v.get("name") == k]
    unknown = [m for m in models if m not in MODELS]
    if unknown:
        raise ConfigError(f"unknown model(s) {unknown}; valid models: {list(MODELS)}")
    # resampled noise: the neural gates train on clean windows plus a fresh draw every batch
    resample = data.train_noise == "resample" and np.any(np.asarray(data.noise_std, float) > 0)
    vehicle = load_vehicle(OmegaConf.to_container(cfg.vehicle, resolve=True))
    # the residual gate's and the distillation teacher's command features, in the thrusters' order
    commands = command_features(data.features, vehicle)

    def plan(name):  # how the job fits model `name`: fit's options, windows scored a class, members
        opts = OmegaConf.to_container(cfg.model[name], resolve=True) or {}
        opts.pop("name", None)
        per_class = opts.pop("eval_windows_per_class", None)
        members = _members(name, opts.pop("members", 1))
        if data.train_jitter:  # fit crops the longer windows: at random (LSTMs) or to the grid's
            opts["crop_length"] = data.series_length
        if name in NEURAL:
            opts = {**dataclasses.asdict(train_cfg), **opts}
        if resample and name in NEURAL:
            opts["augment_noise_std"] = data.noise_std
        if name == "residual":
            opts["features"] = list(data.features)
            opts.setdefault("commands", commands)
        opts["feature_names"] = list(data.features)  # (kept with the saved gate)
        return opts, per_class, members

    for name in models:  # before any work: a bad option stops the job at once, not at the model's turn
        opts, _, _ = plan(name)
        try:
            check_options(name, len(data.features), **opts)
        except (GateError, ConfigError) as exc:  # (a training setting's says train.<key>: the model's own here)
            raise ConfigError(f"model.{name}: {exc}") from None
    num_classes = int(cfg.get("num_classes") or data.num_contexts)
    if not 2 <= num_classes <= data.num_contexts:
        raise ConfigError(f"num_classes must be in [2, data.num_contexts = {data.num_contexts}] (a gate tells "
                          f"contexts apart), got {num_classes}")
    check_writable(workdir)
    config_hash = _config_hash(cfg)
    prev = _previous_results(workdir, config_hash) if cfg.get("skip_completed", True) else None
    if prev is not None and prev.get("complete"):
        log.info("skipping %s: it already completed with this config (results.json)", workdir)
        return prev
    check_features(data.features, vehicle)
    # gates a killed run of this config finished and saved: reused, not trained again
    reusable = {name for name in models if prev is not None and name in prev["models"]
                and _saved(workdir / "gates" / name)}
    # several processes: all train the neural gates together; process 0 alone makes the
    # dataset, fits the other models and writes every file but the joint checkpoints, and
    # the others wait for each of those steps (primary_alone), so that its failure stops them
    primary = is_primary()
    if "minirocket" in models and "minirocket" not in reusable and primary:
        warm_up_minirocket(len(data.features))  # its numba kernels compile while the rest runs
    check_free_space(workdir, data, vehicle, len(models))

    def dataset():
        return cached_dataset(data, vehicle, config_yaml=resolved_yaml(cfg))

    made = primary_alone("making the dataset", dataset)
    ds, path, reused = made if primary else dataset()  # the others read process 0's cached file
    log.info("%s dataset %s: %s", "reusing cached" if reused else "generated", path, ds.states.shape)
    splits = make_splits(ds, num_classes, data.features, data.series_length, data.stride,
                         eval_stride=data.eval_stride, noise_std=data.noise_std, noise_seed=data.noise_seed,
                         clean_train=resample, train_jitter=data.train_jitter)
    clean_train = splits.get("train_clean")
    log.info("windows of %d samples: train %d, val %d, test %d%s", data.series_length,
             *(len(splits[s].y) for s in ("train", "val", "test")),
             f" (the LSTM gates' training windows jittered by 0-{data.train_jitter} samples)"
             if data.train_jitter else "")
    stride, eval_stride = resolve_strides(data.series_length, data.stride, data.eval_stride)
    results: dict[str, Any] = {"experiment": cfg.experiment_name, "num_classes": num_classes,
                               "series_length": data.series_length, "noise_std": data.noise_std,
                               "stride": stride, "eval_stride": eval_stride, "train_noise": data.train_noise,
                               "train_jitter": data.train_jitter,
                               "dataset": str(path), "config_hash": config_hash, "complete": False,
                               # what auvjax.collect reads of the data (before session 53: of .hydra/,
                               # which a later run in the same folder overwrites even when it fails)
                               "vehicle": vehicle.name, "generation": data.generation_dict(),
                               **made_by(),
                               # its last bits depend on the machine and code that simulated it
                               "dataset_made_by": json.loads(ds.made_by) if ds.made_by else None, "models": {}}
    if prev is not None:  # what the killed run trained and what this one trains may come from two machines
        moved = machine_differences(prev.get("machine"))
        if moved:
            log.warning("resuming a job begun on another kind of machine (%s): the gates trained here will not be "
                        "bit-identical to an uninterrupted run there", "; ".join(moved))
            results["resumed_from_machine"] = prev["machine"]
    if primary:
        log.info("on %s", describe())
    if primary and prev is None:  # from now on a killed job is resumed, not run again
        _write_results(workdir, results)
        for stale in (workdir / "checkpoints").glob("*.from_*"):  # another config's twin gates
            shutil.rmtree(stale, ignore_errors=True)
    gates = {}
    ahead = {}  # model -> its gate, made by its twin's fit earlier in the job (auvjax.gate.fit_twins)
    scored_ahead = {}  # model -> that gate's evaluations, made in the same passes as its twin's

    def kept_for(name):  # where that gate waits for its turn on disk too, so that a killed job resumes it
        return workdir / "checkpoints" / f"{name}.from_{TWINS[name]}"

    def reuse(name):
        log.info("reusing %s from the interrupted run in %s", name, workdir)
        gates[name], results["models"][name] = load_saved(workdir / "gates" / name), prev["models"][name]

    if primary and any(m in NEURAL and m not in reusable for m in models):  # once a job: process 0 alone
        _hint_allocator("light_lstm" in models and "light_lstm" not in reusable
                        and (cfg.model.light_lstm or {}).get("remat", build_model("light_lstm", 2).remat))
    teacher = None  # (probabilities of the training windows, info) of the distillation teacher, made once a job
    if train_cfg.distill_weight > 0:
        _check_distillation(models, data, resample)
    for i, name in enumerate(models):
        if name in reusable:
            primary_alone(f"loading {name}", functools.partial(reuse, name))
            continue
        if name not in NEURAL and not primary:
            primary_alone(f"fitting {name}", lambda: None)  # process 0 fits it alone: wait for it
            continue
        opts, per_class, members = plan(name)
        tr, va, te = splits["train"], splits["val"], splits["test"]
        # scored on the grid windows with the fixed noise draw, whatever the training drew
        tr_eval = Split(tr.X[:, :data.series_length], tr.y) if data.train_jitter else tr
        fresh_noise = resample and name in NEURAL
        if fresh_noise:
            tr = clean_train
        # its twin later in the job with the same settings: one fit makes both gates
        twin = TWINS.get(name)
        pair = (twin in models[i + 1:] and twin not in reusable and members == 1
                and plan(twin) == (opts, per_class, 1))
        if name not in ahead and twin and prev is not None and (kept_for(name) / "gate.json").exists():
            log.info("reusing %s, made by %s's fit in the interrupted run", name, twin)
            ahead[name] = load(kept_for(name))
        elif name in ahead:
            log.info("%s: %s", name, _shared_fit_note(name))
        else:
            log.info("training %s%s%s", name, " (fresh training noise every batch)" if fresh_noise else "",
                     f" (and {twin}: one fit makes both)" if pair else "")
        from_twin = name in ahead  # (kept on disk: moved into gates/ when scored, not saved again)
        if per_class is not None:  # selection and scores on a spread subset (slow predictors)
            tr_eval, va, te = (spread_windows(x, int(per_class)) for x in (tr_eval, va, te))
            log.info("%s: scored on %d windows per class (train %d, val %d, test %d)", name, per_class,
                     len(tr_eval.y), len(va.y), len(te.y))

        if name in NEURAL:  # a checkpoint another config left here is replaced, as its results are
            opts["restart_mismatched"] = True
        if name in NEURAL and train_cfg.distill_weight > 0:
            if teacher is None:  # every process scores the windows it trains on (deterministic)
                fit_windows = make_splits(ds, num_classes, data.features, data.series_length, None,
                                          noise_std=data.noise_std, noise_seed=data.noise_seed)["train"]
                teacher = residual_teacher(fit_windows.X, fit_windows.y, va.X, va.y, tr.X, data.features,
                                           progress=train_cfg.progress and primary, commands=commands)
                log.info("distillation teacher: the residual gate on %d samples a context, temperature %.3g, "
                         "val %.4f (%.0f s)", teacher[1]["fit_samples"], teacher[1]["temperature"],
                         teacher[1]["teacher_val_acc"], teacher[1]["teacher_s"])
            opts["teacher_proba"] = teacher[0]

        def train(name=name, pair=pair, **kw):  # this model's gate, and its twin's into `ahead` with `pair`
            if name in ahead:
                return ahead.pop(name)
            kw = {"workdir": workdir / "checkpoints" / name if name in CHECKPOINTED else None, **opts, **kw}
            made = (fit_twins if pair else fit)(tr.X, tr.y, va.X, va.y, model=name, **kw)
            if not pair:
                return made
            ahead[TWINS[name]] = made[TWINS[name]]
            made[TWINS[name]].save(kept_for(TWINS[name]))  # (process 0 writes)
            return made[name]

        score = functools.partial(_score, name=name, splits=(tr_eval, va, te), workdir=workdir, results=results,
                                  gates=gates, train_noise="resample" if fresh_noise else "fixed",
                                  later_settings=train_cfg.later_settings() if name in NEURAL else {},
                                  eval_windows_per_class=per_class,
                                  fitted_with=twin if from_twin else None,
                                  saved=kept_for(name) if from_twin else None,
                                  evaluations=scored_ahead.pop(name, None))
        if name in NEURAL:  # every process trains it, process 0 scores it
            if members > 1:
                gate = _train_members(name, members, train, train_cfg.seed, workdir, fresh=prev is None,
                                      teacher=teacher[1] if "teacher_proba" in opts else None)
            else:
                gate = train()
                if "teacher_proba" in opts:
                    gate.info["teacher"] = teacher[1]
            scoring = functools.partial(score, gate, twin_gate=ahead.get(twin))
            scored_ahead.update(primary_alone(f"scoring {name}", scoring) or {})
        else:
            def fit_and_score(score=score, train=train, name=name, twin=twin):  # called at once: its partials
                gate = train()
                made = score(gate, twin_gate=ahead.get(twin))  # (a shared forest: pickled once, hard-linked)
                shutil.rmtree(workdir / "checkpoints" / name, ignore_errors=True)  # a search's progress: saved now
                return made

            scored_ahead.update(primary_alone(f"fitting {name}", fit_and_score) or {})

    def finish():
        plot_results(workdir, results, gates)
        results["complete"] = True
        _write_results(workdir, results)

    primary_alone("writing the results", finish)
    return results


def _members(name: str, members) -> int:
    """A model's ``members`` option, checked: 1 (one gate) or the size of an ensemble."""
    if isinstance(members, bool) or not isinstance(members, int) or members < 1:
        raise ConfigError(f"model.{name}.members must be an integer >= 1 (the gates of an ensemble), got {members!r}")
    if members > 1 and name not in ENSEMBLE_MODELS:
        raise ConfigError(f"model.{name}.members: ensembles are made of the neural window-level gates "
                          f"{list(ENSEMBLE_MODELS)}, not of {name}")
    return members


def _shared_fit_note(name: str) -> str:
    """What a gate made by its twin's fit is (the log line when its turn comes)."""
    twin = TWINS[name]
    if POOLED.get(name, name) == "mlp":
        return f"the network trained for {twin}, {'pooled over each window' if name in POOLED else 'scored per sample'}"
    return (f"the grid fitted for {twin}, selected on {'window-level' if name in POOLED else 'per-sample'} "
            "validation accuracy")


def _saved(directory: Path) -> bool:
    """Whether ``directory`` holds a whole saved gate or ensemble."""
    return (directory / "gate.json").exists() or (directory / ENSEMBLE_FILE).exists()


def _train_members(name: str, members: int, train, seed: int, workdir: Path, *, fresh: bool,
                   teacher: dict | None) -> Ensemble | None:
    """Train the ``members`` gates of model ``name``'s ensemble, member k with seed ``seed`` + k,
    each checkpointed into ``checkpoints/<name>/member_<k>`` and saved (with its history) as
    soon as it is trained. A member saved by a killed run of this config (not ``fresh``) is
    reused. Returns the ensemble in process 0 (None in the others, which do not score it)."""
    where = workdir / "gates" / name
    if fresh and is_primary() and where.exists():  # members of another config, or of none on record
        shutil.rmtree(where)
    gates = []
    for k in range(members):
        member = where / f"member_{k}"
        if not fresh and (member / "gate.json").exists():
            log.info("reusing %s member %d (seed %d) from the interrupted run", name, k, seed + k)
            gates.append(primary_alone(f"loading {name} member {k}", functools.partial(load, member)))
            continue
        log.info("training %s member %d of %d (seed %d)", name, k + 1, members, seed + k)
        gate = train(seed=seed + k, workdir=workdir / "checkpoints" / name / f"member_{k}")
        if teacher is not None:
            gate.info["teacher"] = teacher
        primary_alone(f"saving {name} member {k}", functools.partial(_save_member, gate, member, workdir,
                                                                       f"{name}_member{k}"))
        gates.append(gate)
    return Ensemble(gates) if is_primary() else None


def _save_member(gate, directory: Path, workdir: Path, label: str) -> None:
    _write_history(workdir, label, gate)
    gate.save(directory)


def _write_history(workdir: Path, label: str, gate) -> None:
    """``history_<label>.json``: the per-epoch record of a gate trained by the optax loop."""
    if gate.history:
        write_text_atomic(workdir / f"history_{label}.json", json.dumps(gate.history.as_dict(), indent=1))


def _check_distillation(models: list[str], data: DataConfig, resample: bool) -> None:
    """``train.distill_weight`` > 0: the teacher scores the training windows the recurrent gates train on."""
    other = [m for m in models if m in NEURAL and m not in TEMPORAL]
    if other:
        raise ConfigError(f"train.distill_weight trains the recurrent gates {sorted(TEMPORAL)} on a teacher's "
                          f"probabilities; {other} selected too (choose e.g. model=light_lstm)")
    if data.train_jitter or resample:
        raise ConfigError("train.distill_weight needs the training windows the teacher scores: not with "
                          + ("data.train_jitter" if data.train_jitter else "data.train_noise=resample"))


@functools.cache
def _hint_allocator(recomputed_gates: bool) -> None:
    """Once a process, before CPU training: say how to train faster (:func:`allocator_hint`)."""
    import jax

    hint = allocator_hint(recomputed_gates) if jax.default_backend() == "cpu" else None
    if hint:
        log.info(hint)


# scikit-learn's SVM and forest: their first prediction compiles nothing (the JAX gates' and
# MiniRocket's numba kernels do), so the test split's scoring pass times their prediction
COMPILES_NOTHING = ("svm", "rf")


def _score(gate, *, name: str, splits, workdir: Path, results: dict[str, Any], gates: dict[str, Any],
           train_noise: str, later_settings: dict[str, Any], eval_windows_per_class: int | None,
           fitted_with: str | None = None, saved: Path | None = None,
           evaluations: dict[str, dict] | None = None, twin_gate=None) -> dict[str, dict[str, dict]]:
    """Score a trained gate (or ensemble) on the (train, val, test) ``splits``, save it with its
    history, and rewrite ``results.json`` with its row: nothing is lost if the job is killed later.
    ``fitted_with``: the twin whose fit made this gate (its row's train time is that fit's);
    ``saved``: a folder where that gate is saved already, moved into place, not written again;
    ``evaluations``: this gate's on the splits, made with its twin's (:func:`evaluate_twins`);
    ``twin_gate``: the gate of its twin, scored later in the job. Returns {twin: its evaluations}
    where the twin holds this gate's forest or network (:func:`scored_in_one_pass`), else {}."""
    tr, va, te = splits
    gates[name] = gate
    ensemble = isinstance(gate, Ensemble)
    share = not ensemble and evaluations is None and twin_gate is not None and scored_in_one_pass([gate, twin_gate])
    twin_evaluations = {}

    def evaluate(key, split):  # the gate's scores, and for an ensemble each member's (one pass of each)
        if ensemble:
            return gate.evaluate_members(split.X, split.y)
        if evaluations is not None:
            return evaluations[key], None
        if share:
            own, twin_evaluations[key] = evaluate_twins([gate, twin_gate], split.X, split.y)
            return own, None
        return gate.evaluate(split.X, split.y), None

    t0 = time.perf_counter()
    test, test_members = evaluate("test", te)
    if evaluations is None and not ensemble and gate.base_model in COMPILES_NOTHING:
        predict_s = (time.perf_counter() - t0) / len(te.y)  # that pass was the prediction
    else:  # it was the warm-up (compilation is not prediction time), or the twin's
        t0 = time.perf_counter()
        gate.predict(te.X)
        predict_s = (time.perf_counter() - t0) / len(te.y)
    (train, train_members), (val, val_members) = evaluate("train", tr), evaluate("val", va)
    row = {
        "train_acc": train["accuracy"],
        "val_acc": val["accuracy"],
        "test_acc": test["accuracy"],
        "epochs": None,
        "train_time_s": gate.train_time_s,
        "predict_time_per_window_s": predict_s,
        "num_params": gate.num_params,
        "per_sample": not gate.temporal,
        "train_noise": train_noise,
        "test_confusion_matrix": test["confusion_matrix"],
        "test_per_class_recall": test["per_class_recall"],
        **later_settings,  # e.g. ema_decay: scored with the averaged weights
    }
    if ensemble:
        members = gate.gates
        row.update(_training_fields(members[0]))  # the members share all but their seed
        row["epochs"] = sum(len(g.history.epoch) for g in members)
        row["members"] = len(members)
        row["member_scores"] = [
            {"seed": g.info["train"]["seed"], "epochs": len(g.history.epoch), "train_time_s": g.train_time_s,
             "train_acc": a["accuracy"], "val_acc": b["accuracy"], "test_acc": c["accuracy"],
             **({"selected": g.info["best"]} if g.info.get("best") is not None else {})}
            for g, a, b, c in zip(members, train_members, val_members, test_members)]
    else:
        row.update(_training_fields(gate))
        if gate.info.get("best") is not None:
            row["selected"] = gate.info["best"]
        _write_history(workdir, name, gate)
    if fitted_with is not None:
        row["fitted_with"] = fitted_with
    if eval_windows_per_class is not None:
        row["eval_windows"] = {"per_class": int(eval_windows_per_class), "train": len(tr.y), "val": len(va.y),
                               "test": len(te.y)}
    results["models"][name] = row
    if saved is not None and (saved / "gate.json").exists():
        _move_saved(gate, saved, workdir / "gates" / name)
    else:
        gate.save(workdir / "gates" / name)
    log.info("%s: train %.3f val %.3f test %.3f (%.1f s)", name, row["train_acc"], row["val_acc"],
             row["test_acc"], row["train_time_s"])
    _write_results(workdir, results)
    return {TWINS[name]: twin_evaluations} if twin_evaluations else {}


def _move_saved(gate, saved: Path, target: Path) -> None:
    """Put the gate saved in ``saved`` at ``target`` (a forest's pickle can be gigabytes)."""
    if target.exists():
        shutil.rmtree(target)
    os.replace(saved, target)
    gate.saved_to = target


def _training_fields(gate) -> dict[str, Any]:
    """What a gate's row records of how it was trained: epochs, the distillation teacher, a
    readout other than the paper's, the training samples a capped fit used."""
    out: dict[str, Any] = {"epochs": len(gate.history.epoch) if gate.history else None}
    if "teacher" in gate.info:  # distilled: what the teacher was
        out["teacher"] = gate.info["teacher"]
    if gate.model_kwargs.get("readout", "last") != "last":  # recorded where it is not the paper's
        out["readout"] = gate.model_kwargs["readout"]
    if "train_samples_used" in gate.info:
        out["train_samples_used"] = gate.info["train_samples_used"]
    return out


def condition_config(cfg: DictConfig, cond: str) -> DictConfig:
    """The config of one ``noise=both`` condition: ``data.noise_std`` 0 ("clean") or
    ``data.noise_condition_std`` ("noise")."""
    c = cfg.copy()
    OmegaConf.set_struct(c, False)
    c.data.noise_std = 0.0 if cond == "clean" else load_data_config(cfg.data).condition_noise_std()
    return c


def _config_hash(cfg: DictConfig) -> str:
    """Hash of the config that determines a job's results (not where files go, nor progress bars)."""
    c = OmegaConf.to_container(cfg, resolve=True)

    def parent(path):  # the dict holding path[-1], or {} where the path is absent
        node = c
        for key in path[:-1]:
            node = node.get(key) if isinstance(node, dict) else None
        return node if isinstance(node, dict) else {}

    for path in UNHASHED_KEYS:
        parent(path).pop(path[-1], None)
    for path, default in ADDED_KEYS.items():  # at its default: the config of an older run
        if parent(path).get(path[-1], default) == default:
            parent(path).pop(path[-1], None)
    return hashlib.sha256(json.dumps(c, sort_keys=True, default=str).encode()).hexdigest()[:16]


def _previous_results(workdir: Path, config_hash: str) -> dict[str, Any] | None:
    path = workdir / "results.json"
    try:
        prev = json.loads(path.read_text())
    except (OSError, json.JSONDecodeError):
        return None
    if prev.get("config_hash") != config_hash:
        if path.exists():
            log.warning("%s holds results of another config: running the job again", workdir)
        return None
    return prev


def check_free_space(workdir: Path, data: DataConfig, vehicle, num_models: int) -> None:
    """Refuse to start when the output and cache folders cannot hold what the job writes.

    The estimate: the dataset (contexts × samples × 15 float64 columns, unless it is
    cached already) and ~50 MB per model (gates, checkpoints, figures). A forest gate can be
    far larger (1.6 GB on D10) and its size is known only once it is fitted; a disk that fills
    up later stops the job with one line (:class:`~auvjax.errors.OutOfSpaceError`), and the
    rerun resumes."""
    need = {workdir: 50e6 * max(1, num_models)}
    target = dataset_path(data, vehicle)
    if not target.exists():
        samples = data.num_contexts * data.duration_s * data.sample_rate_hz
        need[target.parent] = need.get(target.parent, 0.0) + samples * 15 * 8 * 1.1
    for folder, nbytes in need.items():
        free = shutil.disk_usage(existing_ancestor(folder)).free
        if free < nbytes:
            raise ConfigError(f"not enough free disk space in {folder}: the job needs about {nbytes / 1e6:.0f} MB, "
                              f"{free / 1e6:.0f} MB are free")


def _write_results(workdir: Path, results: dict[str, Any]) -> None:
    # atomic: results.json is what a rerun resumes from (finished gates, completion)
    write_text_atomic(workdir / "results.json", json.dumps(results, indent=1))
    lines = [f"# {results['experiment']}: {results['num_classes']} classes, series length "
             f"{results['series_length']}, noise std {results['noise_std']}", "",
             "| model | level | train acc | val acc | test acc | epochs | train time (s) | "
             "predict (ms/window) | parameters |",
             "|---|---|---|---|---|---|---|---|---|"]
    for name, r in results["models"].items():
        lines.append(f"| {name} | {'sample' if r['per_sample'] else 'window'} | {r['train_acc']:.3f} | "
                     f"{r['val_acc']:.3f} | {r['test_acc']:.3f} | "
                     f"{r['epochs'] if r['epochs'] is not None else '-'} | {r['train_time_s']:.1f}"
                     f"{_shared_time_note(r)} | "
                     f"{1e3 * r['predict_time_per_window_s']:.3f} | "
                     f"{r['num_params'] if r['num_params'] is not None else '-'} |")
    write_text_atomic(workdir / "results.md", "\n".join(lines) + "\n")


def _shared_time_note(row: dict[str, Any]) -> str:
    """After a train time in results.md: whose fit it is, for a gate its twin's fit made."""
    return f" ({row['fitted_with']}'s fit)" if row.get("fitted_with") else ""


def plot_results(workdir: Path, results: dict[str, Any], gates: dict[str, Any]) -> None:
    import matplotlib
    import matplotlib.patches
    import matplotlib.ticker

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    title = f"{results['experiment']} ({results['num_classes']} classes, l = {results['series_length']})"
    fig, ax = plt.subplots(figsize=(6, 4))
    curves = {}  # one line a training: an ensemble's members apart, one network's two names (TWINS) together
    for name, gate in gates.items():
        members = gate.gates if isinstance(gate, Ensemble) else [gate]
        for k, g in enumerate(members):
            if g.history and g.history.val_acc:
                label = f"{name} member {k}" if len(members) > 1 else name
                curves.setdefault(id(g.history), (g.history, []))[1].append(label)
    for history, labels in curves.values():
        ax.plot(history.epoch, history.val_acc,
                label=labels[0] + (f" (the network of {', '.join(labels[1:])} too)" if labels[1:] else ""))
    ax.set_xlabel("epoch"), ax.set_ylabel("validation accuracy"), ax.set_title(title, fontsize=10)
    ax.xaxis.set_major_locator(matplotlib.ticker.MaxNLocator(integer=True))
    ax.grid(alpha=0.3)
    if ax.get_legend_handles_labels()[0]:
        ax.legend()
    fig.tight_layout(), fig.savefig(workdir / "val_accuracy.png", dpi=110), plt.close(fig)

    for name, r in results["models"].items():
        cm = np.asarray(r["test_confusion_matrix"], float)
        cm = cm / np.maximum(cm.sum(1, keepdims=True), 1)
        K = cm.shape[0]
        fig, ax = plt.subplots(figsize=(min(10, 2 + 0.45 * K), min(9, 1.6 + 0.4 * K)))
        im = ax.imshow(cm, vmin=0, vmax=1, cmap="Blues")
        if K <= 12:
            for i in range(K):
                for j in range(K):
                    ax.text(j, i, f"{cm[i, j]:.2f}", ha="center", va="center", fontsize=7,
                            color="white" if cm[i, j] > 0.5 else "black")
        ticks = np.arange(K) if K <= 20 else np.arange(0, K, max(1, K // 10))
        ax.set_xticks(ticks), ax.set_yticks(ticks)
        ax.set_xlabel("predicted class"), ax.set_ylabel("true class")
        ax.set_title(f"{name}: test accuracy {r['test_acc']:.3f}", fontsize=10)
        fig.colorbar(im, ax=ax, fraction=0.046), fig.tight_layout()
        fig.savefig(workdir / f"confusion_{name}.png", dpi=110), plt.close(fig)

    names = list(results["models"])[::-1]  # the job's first model on top
    seconds = [results["models"][n]["train_time_s"] for n in names]
    colors = ["C1" if results["models"][n].get("per_sample") else "C0" for n in names]
    fig, ax = plt.subplots(figsize=(6, 1.2 + 0.32 * len(names)))
    ax.barh(names, seconds, color=colors)
    for i, t in enumerate(seconds):
        ax.annotate(f"{t:.3g} s", (t, i), xytext=(3, 0), textcoords="offset points", va="center", fontsize=8)
    ax.set_xscale("log"), ax.set_xlim(right=max(seconds) * 4)  # room for the last label
    ax.xaxis.set_major_formatter(matplotlib.ticker.FuncFormatter(lambda x, _: f"{x:g}"))
    ax.set_xlabel("training time (s)"), ax.set_title(title, fontsize=10)
    ax.legend(handles=[matplotlib.patches.Patch(color="C0", label="labels each window"),
                       matplotlib.patches.Patch(color="C1", label="labels each sample")], fontsize=8)
    fig.tight_layout(), fig.savefig(workdir / "train_time.png", dpi=110), plt.close(fig)


@hydra.main(version_base="1.3", config_path=str(CONF_DIR), config_name="config")
@clean_errors
def main(cfg: DictConfig) -> float | None:
    out = output_dir()
    check_settings(cfg)
    dist = cfg.get("distributed") or {}
    if dist.get("enabled"):
        init_distributed(dist.get("coordinator_address"), dist.get("num_processes"), dist.get("process_id"),
                         dist.get("heartbeat_timeout_s", 100))
        label_process_logs()
        # the joint checkpoints need one shared folder (Hydra's default is a per-process timestamp)
        check_same_on_all(str(out.absolute()), "output folders (set hydra.run.dir to one shared path)")
    t0 = time.perf_counter()
    if cfg.get("noise") == "both":
        # both conditions' configs first: a bad noise setting stops the job before the clean one runs
        conditions = {cond: condition_config(cfg, cond) for cond in NOISE_CONDITIONS}
        summary = {}
        for cond, c in conditions.items():
            summary[cond] = train_and_evaluate(c, out / cond)
        if is_primary():
            write_text_atomic(out / "results.json", json.dumps({"conditions": summary}, indent=1))
        result = summary["clean"]
    else:
        result = train_and_evaluate(cfg, out)
    log.info("done in %.0f s; results, histories and figures in %s", time.perf_counter() - t0, out)
    # the sweepers' objective: the best validation accuracy of this job
    return max((r["val_acc"] for r in result["models"].values()), default=None)


if __name__ == "__main__":
    entry(main)
