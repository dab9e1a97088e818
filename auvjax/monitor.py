"""Online context detection: ``python -m auvjax.monitor [gate=PATH] [log=PATH] ...``.

With no arguments it trains a light LSTM gate for D10's contexts twice — on
simulated switch missions with a per-step loss (``stream``, the selected gate) and on
the D10 windows as in the paper (``windows``) — or reuses the copies cached beside
the dataset (keyed by the data, vehicle and training config), fits the
physics-residual gate beside them, simulates 20 missions that switch from the nominal
vehicle to another D10 context at a random time, and streams both gates through them
sample by sample (:mod:`auvjax.gate.streaming`). Each gate's declaration rule (k
consecutive votes of probability ≥ ``min_prob``) is first calibrated on 50 missions of
another seed (``calibration``; ``calibration.missions=0``: the configured ``k`` and
``min_prob``). It writes to the Hydra output folder:

* ``monitor.json`` — ``{"median_delay_s", "p90_delay_s", "false_switches_per_10000s",
  "step_latency_us", "gate", "k", "min_prob", "calibrated", "gates": {MODEL: {"rule", ...
  per-mission details}}}`` (the top-level numbers and rule are those of the selected gate,
  ``gate``);
* ``monitor.png`` — context probabilities over time for a few missions, the true
  switch and the detection marked;
* ``monitor.md`` — the gates side by side.

``gate=PATH`` streams a saved recurrent or residual gate instead, or a saved ensemble of them
(``Ensemble.save``, as a ``members=n`` job saves ``gates/<name>``); ``log=PATH`` replays a
log file (CSV/HDF5, see ``auvjax.logs``) and writes the declared context changes of
each run with the configured ``k`` and ``min_prob`` (``log_replay.json``,
``log_replay.png``). ``noise=true`` adds the data config's sensor noise
(``data.noise_condition_std``) to the training data and the missions.
``python -m auvjax.monitor --help`` shows the config.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import time
from pathlib import Path
from typing import Any

import hydra
import numpy as np
from omegaconf import DictConfig, OmegaConf

from auvjax._cli import check_writable, clean_errors, entry, log, output_dir
from auvjax.config import DataConfig, load_data_config, structured
from auvjax.errors import ConfigError, GateError
from auvjax.files import write_text_atomic
from auvjax.gate import Ensemble, Gate, cached_gate, fit, fit_or_load, load, load_saved
from auvjax.gate.models import TEMPORAL
from auvjax.gate.residual import check_residual_options
from auvjax.gate.streaming import streaming_gate, train_streaming_gate
from auvjax.gate.train import LATER_KEYS, TrainConfig
from auvjax.generate import cache_key, cached_dataset, check_features, command_features, default_cache_dir
from auvjax.missions import (
    SUMMARY_KEYS,
    Missions,
    calibrate_rule,
    check_missions,
    check_rule,
    declared_changes,
    detection_metrics,
    simulate_missions,
    votes,
)
from auvjax.provenance import describe, made_by
from auvjax.vehicle import CONF_DIR, command_names, load_vehicle
from auvjax.windows import add_noise, make_splits


def gate_cache_dir(data: DataConfig, vehicle, model: str, train: TrainConfig, noise: Any, options: dict) -> Path:
    """Where the default gate of this data, vehicle and training config is cached."""
    # the later keys only when set, so caches made before they existed stay valid
    train_dict = {**{k: v for k, v in dataclasses.asdict(train).items()
                     if k not in ("progress", "resume", *LATER_KEYS)}, **train.later_settings()}
    blob = json.dumps({"dataset": cache_key(data, vehicle), "series_length": data.series_length,
                       "stride": data.stride, "features": list(data.features), "model": model,
                       "train": train_dict, "noise": noise, "options": options,
                       # only when set, so caches made before the key existed stay valid
                       **({"eval_stride": data.eval_stride} if data.eval_stride is not None else {}),
                       **({"train_jitter": data.train_jitter} if data.train_jitter else {})},
                      sort_keys=True)
    return default_cache_dir(data) / f"gate-{model}-{hashlib.sha256(blob.encode()).hexdigest()[:16]}"


def prepare_gates(cfg: DictConfig, data: DataConfig, vehicle, noise_std) -> dict[str, Gate]:
    """The gates to stream, keyed by name, the selected one first: a saved gate
    (``gate=PATH``), or ``gate_model`` trained as ``gate_training`` says (cached),
    and optionally the residual gate.

    A saved gate is loaded and checked against ``data`` first, so a wrong path or a gate of
    other features or fewer contexts stops the job before any simulation; the training
    data set is built only where a gate is trained."""
    K = int(cfg.num_classes or data.num_contexts)
    gates: dict[str, Gate] = {}
    if cfg.gate:
        gate = load_saved(cfg.gate)  # a gate, or an ensemble (e.g. a members=n job's gates/<name>)
        if isinstance(gate, Ensemble):
            log.info("streaming the saved ensemble of %d %s gates %s", len(gate.gates), gate.model, cfg.gate)
        else:
            log.info("streaming the saved %s gate %s", gate.model, cfg.gate)
        gates[gate.model] = gate
        _check_gates(gates, data, K)
    if cfg.gate and not (cfg.compare_residual and "residual" not in gates):
        return gates
    kinds = [] if cfg.gate else [cfg.gate_training] if isinstance(cfg.gate_training, str) else list(cfg.gate_training)
    for kind in kinds:  # before the simulation
        if kind not in ("stream", "windows"):
            raise ConfigError(f"gate_training must be 'stream', 'windows' or a list of them, got {kind!r}")
        if kind == "stream" and cfg.gate_model not in TEMPORAL:
            raise ConfigError(f"gate_training=stream trains a recurrent gate ({sorted(TEMPORAL)}), got "
                              f"gate_model={cfg.gate_model!r}")
    check_features(data.features, vehicle)
    ds, path, reused = cached_dataset(data, vehicle)
    log.info("%s dataset %s", "reusing cached" if reused else "generated", path)
    sp = make_splits(ds, K, data.features, data.series_length, data.stride, eval_stride=data.eval_stride,
                     noise_std=noise_std, noise_seed=data.noise_seed, train_jitter=data.train_jitter)
    tr, va = sp["train"], sp["val"]
    # longer training windows (data.train_jitter): fit crops them, at random for the LSTMs
    crop = {"crop_length": data.series_length} if data.train_jitter else {}
    if not cfg.gate:
        train = structured(TrainConfig, cfg.train, "train")
        opts = OmegaConf.to_container(cfg.gate_options, resolve=True) or {}
        for kind in kinds:
            t0 = time.perf_counter()
            if kind == "windows":
                where = gate_cache_dir(data, vehicle, cfg.gate_model, train, noise_std, opts)
                gate, loaded = fit_or_load(where, tr.X, tr.y, va.X, va.y, model=cfg.gate_model,
                                           feature_names=list(data.features),
                                           **{**dataclasses.asdict(train), **opts, **crop})
            else:
                st = OmegaConf.to_container(cfg.stream_training, resolve=True)
                st_train = structured(TrainConfig, OmegaConf.merge(cfg.train, st.pop("train", None) or {}),
                                      "stream_training.train")
                init_gate = None
                if st.get("init_gate"):  # fine-tune a saved window gate; its content keys the cache
                    init_gate = load(st["init_gate"])
                    st["init_gate"] = hashlib.sha256((Path(st["init_gate"]) / "gate.json").read_bytes()).hexdigest()
                else:
                    st.pop("init_gate", None)  # unset: the key of caches made before the option existed
                where = gate_cache_dir(data, vehicle, cfg.gate_model, st_train, noise_std, {"stream": st})
                gate, loaded = cached_gate(where, lambda wd: train_streaming_gate(
                    vehicle, data, cfg.gate_model, st_train, num_classes=K, noise_std=noise_std, workdir=wd,
                    num_missions=int(st["missions"]), val_missions=int(st["val_missions"]),
                    mission_s=float(st["mission_s"]), switch_range_s=tuple(st["switch_range_s"]),
                    seed=int(st["seed"]), init_gate=init_gate))
            log.info("%s %s gate %s (%.0f s)", "reusing cached" if loaded else "trained", cfg.gate_model, where,
                     time.perf_counter() - t0)
            gates[f"{cfg.gate_model}_{kind}"] = gate
    if cfg.compare_residual and "residual" not in gates:
        gates["residual"] = fit(tr.X, tr.y, va.X, va.y, model="residual", features=list(data.features),
                                commands=command_features(data.features, vehicle),
                                fit_samples=int(cfg.residual.fit_samples),
                                sigma_floor=float(cfg.residual.sigma_floor), **crop)
    _check_gates(gates, data, K)
    return gates


def _check_gates(gates: dict[str, Gate], data: DataConfig, K: int) -> None:
    """A ConfigError for a gate that reads other features or tells fewer than the ``K`` contexts apart."""
    for name, g in gates.items():
        if g.num_features != len(data.features):
            raise ConfigError(f"{name} gate expects {g.num_features} features, data.features has "
                              f"{len(data.features)}")
        if g.feature_names is not None and list(g.feature_names) != list(data.features):
            raise ConfigError(f"{name} gate reads the features {list(g.feature_names)}, data.features is "
                              f"{list(data.features)}: give it the features it was trained on, in that order")
        if g.num_classes < K:
            raise ConfigError(f"{name} gate tells {g.num_classes} contexts apart, the missions switch among {K} "
                              "(data.num_contexts, or num_classes)")


def _stream(gate: Gate, cfg: DictConfig, dt: float):
    kw = {"memory_s": float(cfg.residual.memory_s), "dt": dt} if gate.model == "residual" else {}
    return streaming_gate(gate, **kw)


def make_missions(cfg: DictConfig, data: DataConfig, vehicle, noise_std, num: int, seed: int) -> Missions:
    """``num`` switch missions of the monitor's kind from ``seed`` (noisy when ``cfg.noise``)."""
    missions = simulate_missions(vehicle, data, num_missions=num, duration_s=float(cfg.mission_s),
                                 switch_range_s=tuple(cfg.switch_range_s), num_classes=cfg.num_classes, seed=seed)
    if cfg.noise:
        missions.X = add_noise(missions.X, noise_std, seed + 7)
    return missions


def declaration_rules(gates: dict[str, Gate], cfg: DictConfig, data: DataConfig, vehicle,
                      noise_std) -> dict[str, dict[str, Any]]:
    """Each gate's declaration rule: ``k`` and ``min_prob`` as configured, or, with
    ``calibration.missions > 0``, the rule :func:`~auvjax.missions.calibrate_rule` picks on
    missions of ``calibration.seed`` (never the evaluation missions' seed)."""
    cal = cfg.calibration
    if int(cal.missions) == 0:
        return {name: {"k": int(cfg.k), "min_prob": float(cfg.min_prob), "calibrated": False} for name in gates}
    missions = make_missions(cfg, data, vehicle, noise_std, int(cal.missions), int(cal.seed))
    rules = {}
    for name, gate in gates.items():
        probs = _stream(gate, cfg, missions.dt).run(missions.X)
        r = calibrate_rule(probs, missions, list(cal.k), list(cal.min_prob), float(cal.max_false_per_10000s))
        chosen = next(g for g in r["grid"] if g["k"] == r["k"] and g["min_prob"] == r["min_prob"])
        log.info("%s: declaration rule k = %d, min_prob = %.2f, calibrated on %d missions of seed %d "
                 "(there: median delay %s s, %.2f false switches / 10,000 s%s)", name, r["k"], r["min_prob"],
                 int(cal.missions), int(cal.seed), chosen["median_delay_s"], chosen["false_switches_per_10000s"],
                 "" if r["met"] else f"; no rule of the grid met {r['max_false_per_10000s']}")
        rules[name] = {"k": r["k"], "min_prob": r["min_prob"], "calibrated": True,
                       "calibration": {"missions": int(cal.missions), "seed": int(cal.seed), **r}}
    return rules


def evaluate_missions(gates: dict[str, Gate], missions: Missions, cfg: DictConfig,
                      rules: dict[str, dict[str, Any]]) -> dict[str, Any]:
    """Stream every gate over the missions and score it with its declaration rule
    (:func:`declaration_rules`)."""
    out = {}
    ks = sorted({1, 5, 10, 20, 30, int(cfg.k), *(r["k"] for r in rules.values())})
    for name, gate in gates.items():
        rule = rules[name]
        sg = _stream(gate, cfg, missions.dt)
        t0 = time.perf_counter()
        probs = sg.run(missions.X)
        replay_s = time.perf_counter() - t0
        m = detection_metrics(probs, missions, rule["k"], rule["min_prob"])
        m["rule"] = rule
        m["k_sweep"] = {}  # the delay / false-alarm trade-off of k at the rule's min_prob, same probabilities
        for k in ks:
            mk = detection_metrics(probs, missions, k, rule["min_prob"])
            m["k_sweep"][str(k)] = {key: mk[key] for key in SUMMARY_KEYS}
        latency = sg.step_latency_us()
        m["step_latency_us"], m["step_latency_p99_us"] = latency["median"], latency["p99"]
        m["replay_us_per_sample"] = replay_s / missions.X[:, :, 0].size * 1e6
        m["model"] = gate.model
        m["num_params"] = gate.num_params
        out[name] = (m, probs)
        log.info("%s (%s, k = %d, min_prob = %.2f): median delay %s s, p90 %s s, %d missed, %.2f false switches "
                 "/ 10,000 s, step %.0f µs", name, gate.model, rule["k"], rule["min_prob"], _fmt(m["median_delay_s"]),
                 _fmt(m["p90_delay_s"]), m["missed"], m["false_switches_per_10000s"], m["step_latency_us"])
    return out


def plot_missions(path: Path, missions: Missions, results: dict, num: int = 4) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    num = min(num, len(missions.switch))
    fig, axes = plt.subplots(num, 1, figsize=(8, 1.9 * num + 0.6), sharex=True, squeeze=False)
    styles = ["-", "--", ":"]
    primary, (primary_m, _) = next(iter(results.items()))
    rule = primary_m["rule"]
    for i, ax in enumerate(axes[:, 0]):
        a, b, s = int(missions.before[i]), int(missions.after[i]), missions.switch[i] * missions.dt
        for j, (name, (m, probs)) in enumerate(results.items()):
            ls = styles[j % len(styles)]
            ax.plot(missions.t, probs[i, :, a], ls, color="C0", lw=1.1, label=f"{name}: p(old context)")
            ax.plot(missions.t, probs[i, :, b], ls, color="C3", lw=1.1, label=f"{name}: p(new context)")
            d = m["missions"][i]["delay_s"]
            if d is not None:
                ax.plot([s + d], [1.04], "v", color="C3", ms=6, alpha=0.8)
        ax.axvline(s, color="k", lw=1, alpha=0.6)
        ax.set_ylim(-0.05, 1.1), ax.set_ylabel("probability")
        ax.set_title(f"mission {i}: context {a} → {b} at {s:.0f} s (▼ detected; {primary}: "
                     f"k = {rule['k']}, min p = {rule['min_prob']:g})", fontsize=9)
    axes[0, 0].legend(fontsize=7, loc="center left", ncol=2)
    axes[-1, 0].set_xlabel("time (s)")
    fig.tight_layout(), fig.savefig(path, dpi=110), plt.close(fig)


def read_log(cfg: DictConfig, vehicle, data: DataConfig | None = None):
    """The log of ``log=PATH``, loaded and validated (:func:`auvjax.logs.load_log`); its
    command columns are named after ``vehicle``'s thrusters, and ``log_columns`` gives the log's
    own names where they differ (``log_sample_period_s``: the period of a log without a time
    column). With the gates' ``data``: a ConfigError, before any gate is trained, where the log
    cannot give a feature, and warnings where it is sampled at another rate or logs no
    accelerations (the gates then get differences: :meth:`auvjax.logs.Run.columns`)."""
    from auvjax.identify import resolve_path
    from auvjax.logs import ACCELERATIONS, load_log, unit_warnings

    lg = load_log(resolve_path(cfg.log), command_columns=command_names(vehicle), columns=cfg.get("log_columns"),
                  sample_period_s=cfg.get("log_sample_period_s", MonitorSchema.log_sample_period_s))
    for line in unit_warnings(lg, np.asarray(vehicle.thrusters.command_limit)):
        log.warning("%s", line)
    if data is None:
        return lg
    missing = [n for n in data.features if n not in lg.columns(lg.runs[0])]
    if missing:
        raise ConfigError(f"{lg.source}: the gates need features {missing} that the log lacks")
    bare = [r.run_id for r in lg.runs if r.nu_dot is None]
    if bare and set(ACCELERATIONS) & set(data.features):
        log.warning("%s: runs %s log no accelerations: the gates get central differences of the velocities instead "
                    "(each sample's uses the next one; the gates were trained on exact accelerations)", lg.source, bare)
    if abs(lg.sample_period_s * data.sample_rate_hz - 1.0) > 1e-6:
        if cfg.get("log_resample", MonitorSchema.log_resample):
            log.info("the log is sampled every %.3g s, the gates were trained at %.3g Hz: replaying it resampled to "
                     "their rate (linear interpolation; log_resample=false streams it at its own)",
                     lg.sample_period_s, data.sample_rate_hz)
            return lg.resampled(1.0 / data.sample_rate_hz)
        log.warning("the log is sampled every %.3g s, the gates were trained at %.3g Hz", lg.sample_period_s,
                    data.sample_rate_hz)
    return lg


def replay_log(gates: dict[str, Gate], cfg: DictConfig, data: DataConfig, out: Path, lg) -> dict[str, Any]:
    """Stream the log ``lg`` (:func:`read_log`) through the gates; per run, the declared
    context changes."""
    names = list(data.features)
    report: dict[str, Any] = {"log": str(cfg.log), "sample_period_s": lg.sample_period_s, "k": int(cfg.k),
                              "min_prob": float(cfg.min_prob), **made_by(), "runs": {}}
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(len(lg.runs), 1, figsize=(8, 1.8 * len(lg.runs) + 0.6), squeeze=False)
    for ax, run in zip(axes[:, 0], lg.runs):
        cols = lg.columns(run)
        X = np.stack([cols[n] for n in names], -1)[None]
        entry = {}
        for name, gate in gates.items():
            probs = _stream(gate, cfg, lg.sample_period_s).run(X)[0]
            entry[name] = {"declared_changes": [{"t_s": float(run.t[t]), "context": int(c)}
                                                for t, c in declared_changes(votes(probs, float(cfg.min_prob)),
                                                                             int(cfg.k))],
                           "context_share": np.bincount(probs.argmax(-1), minlength=gate.num_classes).tolist()}
            ax.plot(run.t, probs.max(-1), label=f"{name}: max p")
            ax.plot(run.t, probs.argmax(-1) / max(1, gate.num_classes - 1), ".", ms=1.5,
                    label=f"{name}: argmax / (K-1)")
        ax.set_title(f"run {run.run_id}", fontsize=9), ax.set_ylim(-0.05, 1.05)
        report["runs"][str(run.run_id)] = entry
    axes[0, 0].legend(fontsize=7)
    axes[-1, 0].set_xlabel("time (s)")
    fig.tight_layout(), fig.savefig(out / "log_replay.png", dpi=110), plt.close(fig)
    write_text_atomic(out / "log_replay.json", json.dumps(report, indent=1))
    return report


def _fmt(v: float | None) -> str:
    return "-" if v is None else f"{v:.1f}"


@dataclasses.dataclass
class StreamTrainingSchema:
    missions: int = 1200
    val_missions: int = 200
    mission_s: float = 600.0
    switch_range_s: list[float] = dataclasses.field(default_factory=lambda: [100.0, 500.0])
    seed: int = 1000
    init_gate: str | None = None
    train: dict[str, Any] = dataclasses.field(default_factory=dict)


@dataclasses.dataclass
class ResidualSchema:
    fit_samples: int = 600
    memory_s: float = 10.0
    sigma_floor: float = 1e-3


@dataclasses.dataclass
class CalibrationSchema:
    missions: int = 50
    seed: int = 1
    max_false_per_10000s: float = 1.0
    k: list[int] = dataclasses.field(default_factory=list)
    min_prob: list[float] = dataclasses.field(default_factory=list)


@dataclasses.dataclass
class MonitorSchema:
    """The types of the monitor's own keys (``conf/monitor.yaml`` has their defaults and meaning)."""

    gate: str | None = None
    gate_model: str = "light_lstm"
    gate_training: Any = None  # "stream", "windows" or a list of them
    gate_options: dict[str, Any] = dataclasses.field(default_factory=dict)
    stream_training: StreamTrainingSchema = dataclasses.field(default_factory=StreamTrainingSchema)
    compare_residual: bool = True
    residual: ResidualSchema = dataclasses.field(default_factory=ResidualSchema)
    log: str | None = None
    log_columns: dict[str, str] | None = None
    log_sample_period_s: float = 0.25
    log_resample: bool = True
    missions: int = 20
    mission_s: float = 2000.0
    switch_range_s: list[float] = dataclasses.field(default_factory=lambda: [500.0, 1500.0])
    num_classes: int | None = None
    k: int = 10
    min_prob: float = 0.0
    calibration: CalibrationSchema = dataclasses.field(default_factory=CalibrationSchema)
    noise: bool = False
    seed: int = 0


def check_monitor_settings(cfg: DictConfig, data: DataConfig) -> None:
    """A ConfigError for a monitor setting of the wrong type or value, before any work: the
    declaration rule and its calibration grid, the missions to evaluate on, to calibrate on and
    (when it trains one) to train the gate on."""
    own = {k: v for k, v in cfg.items() if k not in ("data", "train", "vehicle")}  # (the groups: their own schemas)
    s = structured(MonitorSchema, own, "monitor", prefix="")
    K = int(s.num_classes or data.num_contexts)
    check_rule(s.k, s.min_prob)
    if not s.log_sample_period_s > 0:
        raise ConfigError(f"log_sample_period_s must be positive, got {s.log_sample_period_s}")
    try:  # the residual gate's options, as fit will take them
        check_residual_options(fit_samples=s.residual.fit_samples, sigma_floor=s.residual.sigma_floor)
    except GateError as exc:
        raise ConfigError(f"residual: {exc}") from None
    names = ("mission_s", "switch_range_s")
    check_missions(s.missions, s.mission_s, s.switch_range_s, K, ("missions", *names))
    cal = s.calibration
    if cal.missions < 0:
        raise ConfigError(f"calibration.missions must be >= 0, got {cal.missions}")
    if cal.missions:  # (of the evaluation missions' length)
        check_missions(cal.missions, s.mission_s, s.switch_range_s, K, ("calibration.missions", *names))
        if cal.seed == s.seed:
            raise ConfigError(f"calibration.seed must differ from seed ({s.seed}): a rule picked on the "
                              "evaluation missions would be tuned on them")
        if not cal.k or not cal.min_prob:
            raise ConfigError("the calibration grid needs at least one k and one min_prob")
        for k in cal.k:
            check_rule(k=k, prefix="calibration.")
        for p in cal.min_prob:
            check_rule(min_prob=p, prefix="calibration.")
    training = [s.gate_training] if isinstance(s.gate_training, str) else list(s.gate_training or [])
    if not s.gate and "stream" in training:
        st = s.stream_training
        for key in ("missions", "val_missions"):
            check_missions(getattr(st, key), st.mission_s, st.switch_range_s, K,
                           [f"stream_training.{k}" for k in (key, *names)])


def monitor(cfg: DictConfig, out: Path) -> dict[str, Any]:
    """Everything the command does, writing into ``out`` (testable without Hydra)."""
    check_writable(out)
    data = load_data_config(cfg.data)
    check_monitor_settings(cfg, data)
    vehicle = load_vehicle(OmegaConf.to_container(cfg.vehicle, resolve=True))
    noise_std = data.condition_noise_std() if cfg.noise else 0.0
    lg = read_log(cfg, vehicle, data) if cfg.log else None  # a bad log stops the job before any gate is trained
    gates = prepare_gates(cfg, data, vehicle, noise_std)
    if cfg.log:
        return replay_log(gates, cfg, data, out, lg)
    rules = declaration_rules(gates, cfg, data, vehicle, noise_std)
    missions = make_missions(cfg, data, vehicle, noise_std, int(cfg.missions), int(cfg.seed))
    results = evaluate_missions(gates, missions, cfg, rules)
    primary = next(iter(gates))
    main_m = results[primary][0]
    summary = {key: main_m[key] for key in ("median_delay_s", "p90_delay_s", "false_switches_per_10000s",
                                            "step_latency_us")}
    summary.update(gate=primary, model=gates[primary].model, k=rules[primary]["k"],
                   min_prob=rules[primary]["min_prob"], calibrated=rules[primary]["calibrated"],
                   missions=int(cfg.missions),
                   noise=bool(cfg.noise), mission_s=float(cfg.mission_s),
                   num_classes=int(cfg.num_classes or data.num_contexts),
                   gates={name: m for name, (m, _) in results.items()}, **made_by())
    write_text_atomic(out / "monitor.json", json.dumps(summary, indent=1))
    lines = ["| gate | model | rule (k, min p) | median delay (s) | p90 delay (s) | missed | "
             "false switches / 10,000 s | step latency (µs) |", "|---|---|---|---|---|---|---|---|"]
    for name, (m, _) in results.items():
        r = m["rule"]
        rule = f"{r['k']}, {r['min_prob']:g}" + (" (calibrated)" if r["calibrated"] else "")
        lines.append(f"| {name} | {m['model']} | {rule} | {_fmt(m['median_delay_s'])} | {_fmt(m['p90_delay_s'])} | "
                     f"{m['missed']} | {m['false_switches_per_10000s']:.2f} | {m['step_latency_us']:.0f} |")
    if int(cfg.calibration.missions):
        lines += ["", f"Rules calibrated on {int(cfg.calibration.missions)} missions of seed "
                  f"{int(cfg.calibration.seed)} (evaluation: seed {int(cfg.seed)}): the shortest median delay with no "
                  f"missed switch and ≤ {float(cfg.calibration.max_false_per_10000s):g} false switches per 10,000 s "
                  "there (else the fewest missed, then the fewest false switches); median delay (s) / false "
                  "switches per 10,000 s on the calibration missions", ""]
        grid = next(iter(results.values()))[0]["rule"]["calibration"]["grid"]
        ps = sorted({g["min_prob"] for g in grid})
        lines += ["| gate | k | " + " | ".join(f"min p = {p:g}" for p in ps) + " |", "|---|---|" + "---|" * len(ps)]
        for name, (m, _) in results.items():
            cal = m["rule"]["calibration"]["grid"]
            for k in sorted({g["k"] for g in cal}):
                cells = [f"{_fmt(g['median_delay_s'])} / {g['false_switches_per_10000s']:.2f}"
                         + (f" ({g['missed']} missed)" if g["missed"] else "")
                         + (" ✓" if (g["k"], g["min_prob"]) == (m["rule"]["k"], m["rule"]["min_prob"]) else "")
                         for p in ps for g in cal if g["k"] == k and g["min_prob"] == p]
                lines.append(f"| {name} | {k} | " + " | ".join(cells) + " |")
    lines += ["", "Trade-off of k at each gate's min p (evaluation missions, same probabilities): median delay (s) / "
              "false switches per 10,000 s", "",
              "| gate | " + " | ".join(f"k = {k}" for k in main_m["k_sweep"]) + " |",
              "|---|" + "---|" * len(main_m["k_sweep"])]
    for name, (m, _) in results.items():
        cells = [f"{_fmt(v['median_delay_s'])} / {v['false_switches_per_10000s']:.2f}"
                 for v in m["k_sweep"].values()]
        lines.append(f"| {name} | " + " | ".join(cells) + " |")
    write_text_atomic(out / "monitor.md", "\n".join(lines) + "\n")
    plot_missions(out / "monitor.png", missions, results)
    return summary


@hydra.main(version_base="1.3", config_path=str(CONF_DIR), config_name="monitor")
@clean_errors
def main(cfg: DictConfig) -> None:
    out = output_dir()
    t0 = time.perf_counter()
    log.info("on %s", describe())
    monitor(cfg, out)
    what = "log_replay.json and log_replay.png" if cfg.log else "monitor.json, monitor.md and monitor.png"
    log.info("done in %.0f s; %s in %s", time.perf_counter() - t0, what, out)


if __name__ == "__main__":
    entry(main)
