"""Generate a multi-context dataset: ``python -m auvjax.generate experiment=ten_classes data.path=OUT.h5``.

The library functions (:func:`build_dataset`, :func:`cached_dataset`) are what the
CLI and :mod:`auvjax.run` call; the Hydra ``main`` only wires the config to them.
"""

from __future__ import annotations

import hashlib
import json
import os
import time
from pathlib import Path
from typing import Any

import hydra
import numpy as np
from flax import serialization
from omegaconf import DictConfig, OmegaConf

from auvjax._cli import check_writable, clean_errors, entry, log, output_dir
from auvjax.config import DataConfig, check_settings, load_data_config
from auvjax.contexts import ContextSpec, check_distinct_contexts, context_table, stack_contexts
from auvjax.dataset import Dataset, read_dataset, write_dataset
from auvjax.errors import ConfigError, DatasetError
from auvjax.inputs import SineExcitation, draw_excitations
from auvjax.provenance import made_by
from auvjax.simulate import simulate
from auvjax.vehicle import CONF_DIR, Vehicle, command_names, load_vehicle, planar_inert, to_planar, vehicle_to_dict


def dataset_columns(thruster_names: tuple[str, ...]) -> list[str]:
    """Column order of ``/states``."""
    return ["u", "v", "r", "udot", "vdot", "rdot", "x", "y", "psi", *thruster_names,
            "tau_X", "tau_Y", "tau_N"]


def vehicle_columns(vehicle: Vehicle) -> list[str]:
    """The columns of a dataset generated for ``vehicle`` (:func:`dataset_columns` of its thrusters)."""
    return dataset_columns(command_names(vehicle))


def refuse_folder(path: Path) -> None:
    """A ConfigError for a ``data.path`` that names a folder: checked before the simulation."""
    if path.is_dir():
        raise ConfigError(f"data.path {path} is a folder; name the dataset file (e.g. {path / 'dataset.h5'})")


def check_features(features, vehicle: Vehicle) -> None:
    """A ConfigError for a name in ``features`` (``data.features``) that a dataset generated for
    ``vehicle`` has no column of: checked before the simulation, not after it."""
    columns = vehicle_columns(vehicle)
    unknown = [f for f in features if f not in columns]
    if unknown:
        raise ConfigError(f"data.features: no column {unknown[0]!r} in a dataset of vehicle {vehicle.name!r}; "
                          f"its columns: {columns}")
    # some thrusters' commands but not all: most likely the default list on a vehicle of other thrusters
    # (a thruster that pushes nothing in the plane, a vertical one, leaves the planar motion alone)
    inert = planar_inert(to_planar(vehicle))
    left_out = [c for c, still in zip(command_names(vehicle), inert) if c not in features and not still]
    if left_out and len(left_out) < vehicle.thrusters.num_thrusters:
        log.warning("data.features leaves out the commands of thrusters %s of vehicle %r: the gates will not "
                    "see them (add them to data.features, and a std each to data.noise_condition_std)",
                    left_out, vehicle.name)


def command_features(features, vehicle: Vehicle) -> list[str]:
    """The entries of ``features`` that are ``vehicle``'s thruster commands, in the thrusters'
    order (what the residual gate's ``commands`` option takes)."""
    return [c for c in command_names(vehicle) if c in features]


def data_excitations(data: DataConfig, num_thrusters: int) -> SineExcitation:
    """The contexts' thruster commands as ``data`` draws them (one entry per context)."""
    return draw_excitations(data.seed, data.num_contexts, num_thrusters, data.duration_s,
                            amplitude=data.amplitude, period_range_s=tuple(data.period_range_s),
                            segment_s=data.period_hold_s)


def data_contexts(data: DataConfig, vehicle: Vehicle, num_contexts: int | None = None) -> list[ContextSpec]:
    """The first ``num_contexts`` (default: ``data.num_contexts``) contexts of the table as
    ``data`` sets them, for ``vehicle``; a ConfigError where two would be one planar vehicle
    (:func:`~auvjax.contexts.check_distinct_contexts`)."""
    planar = to_planar(vehicle)
    specs = context_table(num_contexts or data.num_contexts, planar.thrusters.num_thrusters, data.seed,
                          damage_factor=data.damage_factor, damping_factor=data.damping_factor,
                          random_range=tuple(data.random_range))
    check_distinct_contexts(planar, specs)
    return specs


def build_dataset(data: DataConfig, vehicle: Vehicle, *, config_yaml: str = "",
                  progress: bool = True, excitation: SineExcitation | None = None) -> Dataset:
    """Simulate every context of ``data`` for ``vehicle`` (the nominal context).

    ``excitation`` replaces the thruster commands drawn from ``data`` (one entry per
    context, as :func:`~auvjax.inputs.draw_excitations` returns them), e.g. to simulate
    each context with another context's commands."""
    data.validate()
    planar = to_planar(vehicle)
    n = planar.thrusters.num_thrusters
    limit = float(np.min(np.asarray(planar.thrusters.command_limit)))
    if data.amplitude > limit:
        raise ConfigError(f"data.amplitude = {data.amplitude} exceeds the thrusters' command "
                          f"limit {limit} of vehicle {vehicle.name!r}")
    specs = data_contexts(data, vehicle)
    params = stack_contexts(planar, specs)
    exc = excitation if excitation is not None else data_excitations(data, n)
    descriptions = [s.description for s in specs]
    sim = simulate(params, exc, data.duration_s, data.sample_rate_hz, solver=data.solver,
                   substeps=data.substeps, adaptive=data.adaptive, rtol=data.rtol,
                   atol=data.atol, descriptions=descriptions, progress=progress)
    states = np.concatenate([sim.nu, sim.nu_dot, sim.eta, sim.cmd, sim.tau], axis=-1)
    return Dataset(
        states=states,
        columns=vehicle_columns(vehicle),
        labels=np.asarray([s.label for s in specs], dtype=np.int64),
        descriptions=descriptions,
        time=np.asarray(sim.t),
        sample_rate_hz=data.sample_rate_hz,
        seed=data.seed,
        config=config_yaml,
        made_by=json.dumps(made_by()),  # the last bits of the data depend on the machine and the code
        params=_without_none(serialization.to_state_dict(params)),
        contexts={
            "kind": np.asarray([s.kind for s in specs], dtype=object),
            "damping_scale": np.asarray([s.damping_scale for s in specs]),
            "thruster_gain": np.asarray([s.thruster_gain for s in specs]),
        },
        excitation={"amplitude": np.asarray(exc.amplitude), "period": np.asarray(exc.period),
                    "phase0": np.asarray(exc.phase0)},
    )


def _without_none(tree: dict[str, Any]) -> dict[str, Any]:
    """The state dict without absent optional fields (symmetric thrusters' reverse coefficients)."""
    return {k: _without_none(v) if isinstance(v, dict) else v for k, v in tree.items() if v is not None}


def _jsonable(x: Any) -> Any:
    return np.asarray(x).tolist() if hasattr(x, "shape") else x


def cache_key(data: DataConfig, vehicle: Vehicle) -> str:
    """Hash of everything that determines the simulated data."""
    vehicle_dict = vehicle_to_dict(vehicle)
    blob = json.dumps({"data": data.generation_dict(), "vehicle": vehicle_dict,
                       "format": 1}, sort_keys=True, default=_jsonable)
    return hashlib.sha256(blob.encode()).hexdigest()[:16]


def default_cache_dir(data: DataConfig) -> Path:
    if data.cache_dir:
        return Path(data.cache_dir).expanduser()
    return Path(os.environ.get("AUVJAX_CACHE", Path.home() / ".cache" / "auvjax"))


def dataset_path(data: DataConfig, vehicle: Vehicle) -> Path:
    """Where :func:`cached_dataset` keeps the dataset of ``data``: ``data.path`` or the cache file."""
    return Path(data.path) if data.path else default_cache_dir(data) / f"dataset-{cache_key(data, vehicle)}.h5"


def cached_dataset(data: DataConfig, vehicle: Vehicle, *, config_yaml: str = "",
                   progress: bool = True) -> tuple[Dataset, Path, bool]:
    """The dataset for ``data``: reused from the cache when its key matches, else generated.

    The cache file is named by :func:`cache_key`, a hash of the generating config and the
    vehicle, so a changed config never reuses a stale file; files are written atomically,
    so a half-written one is never found. A cached file that does not read back, or that
    another config made, is regenerated. A file the user named (``data.path``) is only ever
    read: one that is not an auvjax dataset, or the dataset of another config or vehicle, is
    left as it is (a ``ConfigError``: it may be the user's own). Returns (dataset, path, reused).
    """
    key = cache_key(data, vehicle)
    path = dataset_path(data, vehicle)
    refuse_folder(path)
    if path.exists():
        try:
            ds = read_dataset(path)
            if ds.cache_key == key:
                return ds, path, True
            if data.path:  # the user's file: perhaps their own data, or another config's they still use
                raise ConfigError(f"data.path {path} holds the dataset of another config or vehicle (key "
                                  f"{ds.cache_key!r}; this config's is {key!r}); it is left as it is: delete it, "
                                  "name another file, or leave data.path unset (the cache keeps a file per config)")
            log.warning("%s was generated from another config or vehicle (key %r, want %r): "
                        "regenerating", path, ds.cache_key, key)
        except DatasetError as exc:
            if data.path:  # a file the user named that auvjax did not write: never overwritten
                raise ConfigError(f"data.path {path} exists and is not an auvjax dataset ({exc}); it is left "
                                  "as it is: delete it or name another file") from None
            log.warning("cached dataset unusable, regenerating: %s", exc)
    where = "the folder of data.path" if data.path else "the dataset cache (data.cache_dir)"
    check_writable(path.parent, where)  # before the simulation, not after it
    ds = build_dataset(data, vehicle, config_yaml=config_yaml, progress=progress)
    ds.cache_key = key
    write_dataset(path, ds)
    return ds, path, False


def resolved_yaml(cfg: DictConfig) -> str:
    return OmegaConf.to_yaml(cfg, resolve=True)


@hydra.main(version_base="1.3", config_path=str(CONF_DIR), config_name="config")
@clean_errors
def main(cfg: DictConfig) -> None:
    check_settings(cfg)
    data = load_data_config(cfg.data)
    vehicle = load_vehicle(OmegaConf.to_container(cfg.vehicle, resolve=True))
    out = Path(data.path) if data.path else output_dir() / "dataset.h5"
    refuse_folder(out)
    check_writable(out.parent)
    t0 = time.perf_counter()
    log.info("simulating %d contexts x %.0f s at %g Hz (vehicle %s, solver %s)",
             data.num_contexts, data.duration_s, data.sample_rate_hz, vehicle.name, data.solver)
    ds = build_dataset(data, vehicle, config_yaml=resolved_yaml(cfg))
    ds.cache_key = cache_key(data, vehicle)  # so a job with data.path=OUT and this config reads it as its own
    write_dataset(out, ds)
    log.info("wrote %s: states %s in %.1f s", out, ds.states.shape, time.perf_counter() - t0)


if __name__ == "__main__":
    entry(main)
