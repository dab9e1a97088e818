"""Identify a vehicle from logs: ``python -m auvjax.identify sysid.data=PATH [sysid.eval_runs=[6]]``.

A log whose columns are named otherwise than auvjax's (``u v r``, ``udot vdot rdot``, the
prior's thruster names, ``run``, ``t``) is read through ``sysid.columns``:
``'sysid.columns={u: surge, t: time_s}'``.

Writes to the Hydra output directory: ``vehicle.yaml`` (loadable as
``conf/vehicle/<name>.yaml``), ``report.json``, ``eval_predictions.csv``, ``fit.png``
and ``history.json``. While it fits, ``checkpoints/simulation_error.pkl`` keeps the
simulation-error fit's progress: the same command with the same ``hydra.run.dir`` resumes a
killed identification from there (deleted once the outputs are written), and skips a finished
one (``report.json`` records its ``config_hash``: the settings, the log files' bytes and the
prior; ``skip_completed=false`` redoes it).
"""

from __future__ import annotations

import contextlib
import dataclasses
import hashlib
import json
import os
from pathlib import Path

# equinox's runtime checks inside diffrax's solve (its inputs: the save times increasing and
# inside [t0, t1]) are host callbacks, and JAX never keeps a program with one in its persistent
# compilation cache: every identification compiled its ~16 s of programs afresh. The windowed
# solves here take fixed steps on save times the code builds, so those checks cannot fire; with
# "nan" one that did would make its result NaN (a skipped Adam step, never NaN parameters)
# instead of raising. Set before diffrax is imported, by the entry point only (a module that
# imports this one keeps equinox's default); a value the user set is kept.
if __name__ == "__main__":
    os.environ.setdefault("EQX_ON_ERROR", "nan")

import hydra
import numpy as np
from omegaconf import DictConfig, OmegaConf

from auvjax._cli import check_writable, clean_errors, entry, log, output_dir
from auvjax.config import check_settings, structured
from auvjax.files import write_csv_atomic, write_text_atomic
from auvjax.logs import load_log
from auvjax.provenance import describe, made_by
from auvjax.sysid import DOF, Identification, SysIdConfig, fitted_thrusters, identify
from auvjax.vehicle import CONF_DIR, command_names, load_vehicle, save_vehicle, vehicle_to_dict

PROJECT_ROOT = CONF_DIR.parent


def resolve_path(path: str) -> Path:
    """A relative path is tried against the working directory, then the project root."""
    p = Path(path).expanduser()
    if p.is_absolute() or p.exists():
        return p
    return PROJECT_ROOT / p if (PROJECT_ROOT / p).exists() else p


OUTPUTS = ("vehicle.yaml", "report.json", "history.json", "eval_predictions.csv", "fit.png")


def identification_key(cfg: SysIdConfig, logs: list[Path], prior) -> str:
    """What an identification computes from (a digest): its settings (not the progress bar),
    the bytes of its log files and the prior vehicle. A folder whose ``report.json`` records
    the same key holds this identification's outputs."""
    h = hashlib.sha256()
    settings = {k: v for k, v in dataclasses.asdict(cfg).items() if k not in ("progress", "data", "eval_data")}
    if not settings["columns"]:  # (the key of an identification from before the setting)
        del settings["columns"]
    h.update(json.dumps({"settings": settings, "prior": vehicle_to_dict(prior)}, sort_keys=True, default=str).encode())
    for path in logs:  # the data itself, wherever the file lies
        with open(path, "rb") as f:
            h.update(hashlib.file_digest(f, "sha256").digest())
    return h.hexdigest()[:16]


def completed(out: Path, key: str) -> bool:
    """Whether ``out`` holds every output of the identification ``key``."""
    try:
        done = json.loads((out / "report.json").read_text()).get("config_hash") == key
    except (OSError, ValueError, AttributeError):
        return False
    return done and all((out / name).exists() for name in OUTPUTS)


def write_outputs(result: Identification, out: Path, key: str | None = None) -> None:
    """vehicle.yaml, report.json, history.json, eval_predictions.csv and fit.png in ``out``."""
    notes = ("Identified by auvjax.identify from logs; planar terms fitted, heave/roll/pitch "
             "from the prior. Eval NRMSE (30 s free simulation): "
             + ", ".join(f"{d} {result.report['eval']['nrmse_sim_30s'][d]:.3f}" for d in DOF))
    save_vehicle(result.vehicle, out / "vehicle.yaml", notes=notes)
    h = result.history
    write_text_atomic(out / "history.json", json.dumps(
        {"step": h.step, "train_loss": h.train_loss, "val_loss": h.val_loss, "seconds": h.seconds,
         **({"resumed": h.resumed} if h.resumed else {})}, indent=1))
    win, sim = result.eval_windows, result.eval_sim
    write_csv_atomic(out / "eval_predictions.csv", ["run", "window", "step", "u", "v", "r", "u_sim", "v_sim", "r_sim"],
                     ([int(win.run[k]), k, s, *(f"{x:.6g}" for x in win.nu[k, s]), *(f"{x:.6g}" for x in sim[k, s])]
                      for k in range(win.nu.shape[0]) for s in range(win.nu.shape[1])))
    plot_fit(win, sim, out / "fit.png", result.report)
    # last: with its key, the report says that every output above is this identification's
    write_text_atomic(out / "report.json", json.dumps(
        {**result.report, **made_by(), **({"config_hash": key} if key else {})}, indent=1))


def plot_fit(win, sim, path: Path, report: dict, max_windows: int = 4) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    picks = np.linspace(0, win.nu.shape[0] - 1, min(max_windows, win.nu.shape[0])).astype(int)
    units = {"u": "m/s", "v": "m/s", "r": "rad/s"}
    fig, axes = plt.subplots(3, len(picks), figsize=(3.2 * len(picks), 6.5), sharex=True, squeeze=False)
    t = np.arange(win.nu.shape[1]) * win.dt
    for j, k in enumerate(picks):
        for i, d in enumerate(DOF):
            ax = axes[i, j]
            ax.plot(t, win.nu[k, :, i], "k-", lw=1.2, label="measured")
            ax.plot(t, sim[k, :, i], "C1--", lw=1.2, label="simulated")
            if j == 0:
                ax.set_ylabel(f"{d} [{units[d]}]")
            if i == 0:
                ax.set_title(f"run {win.run[k]}, t0 = {win.start[k] * win.dt:.0f} s", fontsize=9)
            if i == 2:
                ax.set_xlabel("time in window [s]")
    axes[0, 0].legend(fontsize=8)
    e = report["eval"]["nrmse_sim_30s"]
    fig.suptitle("Free simulation from the measured state on eval runs "
                 f"(NRMSE u {e['u']:.2f}, v {e['v']:.2f}, r {e['r']:.2f})", fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


@hydra.main(version_base="1.3", config_path=str(CONF_DIR), config_name="config")
@clean_errors
def main(cfg: DictConfig) -> None:
    check_settings(cfg)
    scfg: SysIdConfig = structured(SysIdConfig, cfg.sysid, "sysid")
    out = output_dir()
    check_writable(out)
    prior = load_vehicle(resolve_path(scfg.prior) if Path(scfg.prior).suffix else scfg.prior)
    # the logs' command columns are named after the prior's thrusters (th1 … thn if it names none);
    # a thruster that pushes nothing in the plane (a vertical one) is not fitted, nor its column read
    commands = [command_names(prior)[j] for j in fitted_thrusters(prior)]
    unread = set(command_names(prior)) - set(commands)
    columns = {k: v for k, v in (scfg.columns or {}).items() if k not in unread}
    read = dict(sample_period_s=scfg.sample_period_s, command_columns=commands, columns=columns)
    default = SysIdConfig()
    if scfg.name == default.name and scfg.prior != default.prior and not prior.name.startswith(default.name):
        log.warning("the identified vehicle is named %r (sysid.name's default, Dagon's) though the prior is %r; "
                    "pass sysid.name=NAME", scfg.name, prior.name)
    data = load_log(resolve_path(scfg.data), **read)
    eval_log = load_log(resolve_path(scfg.eval_data), **read) if scfg.eval_data else None
    key = identification_key(scfg, [Path(data.source)] + ([Path(eval_log.source)] if eval_log else []), prior)
    if cfg.get("skip_completed", True) and completed(out, key):
        log.info("skipping %s: it already holds this identification (report.json; skip_completed=false redoes "
                 "it)", out)
        return
    log.info("identifying %s from %s: runs %s (%d samples), on %s", scfg.name, data.source, data.run_ids,
             sum(len(r) for r in data.runs), describe())
    checkpoint = out / "checkpoints" / "simulation_error.pkl"
    result = identify(data, prior, scfg, eval_log, checkpoint=checkpoint)
    write_outputs(result, out, key)
    checkpoint.unlink(missing_ok=True)
    with contextlib.suppress(OSError):  # (unless something else is kept there)
        checkpoint.parent.rmdir()
    r = result.report
    for split in ("train", "eval"):
        log.info("%s NRMSE 30 s sim: %s | accel: %s", split,
                 {k: round(v, 3) for k, v in r[split]["nrmse_sim_30s"].items()},
                 {k: round(v, 3) for k, v in r[split].get("nrmse_accel", {}).items()})
    log.info("equation-error baseline eval 30 s sim: %s",
             {k: round(v, 3) for k, v in r["equation_error"]["eval"]["nrmse_sim_30s"].items()})
    log.info("done in %.0f s; wrote vehicle.yaml, report.json, eval_predictions.csv, fit.png to %s",
             r["timing"]["total_s"], out)
    OmegaConf.save(cfg, out / "config.yaml")


if __name__ == "__main__":
    entry(main)
