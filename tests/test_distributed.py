"""One job over several processes (auvjax.distributed): two local processes, one CPU device
each, joined through JAX's distributed service and gloo, must train the same gate, bit for
bit, and the gate that one process trains on two devices, to float rounding (across
processes the step all-reduces one flat vector instead of one per leaf, which changes
XLA's fusion of the gradient reductions: about 1e-9 in the validation loss)."""

import json
import os
import socket
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import numpy as np
import pytest

from .conftest import ROOT

FIT = textwrap.dedent(f"""
    import json, sys
    import numpy as np
    sys.path.insert(0, {str(ROOT)!r})
    n, pid, port, workdir, out, epochs = int(sys.argv[1]), int(sys.argv[2]), sys.argv[3], sys.argv[4], sys.argv[5], \\
        int(sys.argv[6])
    if n > 1:
        from auvjax.distributed import init_distributed
        init_distributed(f"127.0.0.1:{{port}}", n, pid)
    import jax
    from auvjax.errors import ConfigError
    from auvjax.gate import fit
    from tests.toys import toy
    X, y = toy(n_per_class=12)
    Xv, yv = toy(n_per_class=5, seed=1)
    kw = dict(model="light_lstm", batch_size=8, progress=False, patience=100, seed=3)
    if n > 1:
        for devices in (1, 3):
            try:
                fit(X, y, Xv, yv, max_epochs=1, devices=devices, **kw)
            except ConfigError as exc:
                assert "a job of 2 processes trains on all 2 of their devices; leave train.devices null" in str(exc)
            else:
                raise AssertionError(f"train.devices={{devices}} accepted in a job of two processes")
    gate = fit(X, y, Xv, yv, max_epochs=epochs, workdir=workdir, **kw)
    gate.save(out + "_gate")  # process 0 alone writes
    np.save(out + ".npy", gate.predict_proba(Xv))
    json.dump(gate.history.as_dict(), open(out + ".json", "w"))
    """)


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def two_processes(args_of, timeout=300, env_of=lambda pid: None):
    """Start processes 0 and 1 with ``args_of(pid)`` (in the environment ``env_of(pid)``) and wait for both."""
    procs = [subprocess.Popen(args_of(pid), cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                              env=env_of(pid)) for pid in (0, 1)]
    outs = [p.communicate(timeout=timeout)[0] for p in procs]
    return [p.returncode for p in procs], outs


def two_devices_env():
    return {**os.environ, "XLA_FLAGS": f"{os.environ.get('XLA_FLAGS', '')} --xla_force_host_platform_device_count=2"}


def test_two_processes_train_and_resume_the_gate_of_one_process_on_two_devices(tmp_path):
    script = tmp_path / "fit.py"
    script.write_text(FIT)
    shared = tmp_path / "shared"  # the joint checkpoint folder

    def job(epochs, port):
        return lambda pid: [sys.executable, str(script), "2", str(pid), str(port), str(shared),
                            str(tmp_path / f"p{pid}_{epochs}"), str(epochs)]

    rcs, outs = two_processes(job(3, free_port()))
    assert rcs == [0, 0], "\n".join(o[-3000:] for o in outs)
    rcs, outs = two_processes(job(5, free_port()))  # resumes from the joint checkpoint of epoch 3
    assert rcs == [0, 0], "\n".join(o[-3000:] for o in outs)
    ref = subprocess.run([sys.executable, str(script), "1", "0", "0", str(tmp_path / "ref"), str(tmp_path / "ref"),
                          "5"], cwd=ROOT, env=two_devices_env(), capture_output=True, text=True, timeout=300)
    assert ref.returncode == 0, ref.stderr[-3000:]
    h0, h1, href = (json.loads((tmp_path / f"{k}.json").read_text()) for k in ("p0_5", "p1_5", "ref"))
    assert h0["epoch"] == [1, 2, 3, 4, 5] and h0["resumed_from"] == 3
    assert h0["val_loss"] == h1["val_loss"]
    np.testing.assert_allclose(h0["val_loss"], href["val_loss"], rtol=1e-6)
    p0, p1, pref = (np.load(tmp_path / f"{k}.npy") for k in ("p0_5", "p1_5", "ref"))
    np.testing.assert_array_equal(p0, p1)
    np.testing.assert_allclose(p0, pref, atol=1e-6)
    # process 0 alone wrote the readable history (the one of the resumed run) and the gate
    assert json.loads((shared / "history.json").read_text())["val_loss"] == h0["val_loss"]
    assert (tmp_path / "p0_5_gate" / "gate.json").exists() and not (tmp_path / "p1_5_gate").exists()


def slurm_env(job_id):
    """``env_of(pid)`` for two SLURM tasks of job ``job_id`` on this host."""
    return lambda pid: {**os.environ, "SLURM_JOB_ID": str(job_id), "SLURM_STEP_NODELIST": "localhost",
                        "SLURM_NTASKS": "2", "SLURM_PROCID": str(pid), "SLURM_LOCALID": str(pid)}


def free_slurm_job_id() -> int:
    """A job id whose coordinator port (JAX's: 61440 + job id mod 4096) is free here."""
    for job_id in np.random.default_rng().permutation(2**12):
        with socket.socket() as s:
            try:
                s.bind(("127.0.0.1", 61440 + int(job_id)))
                return int(job_id)
            except OSError:
                continue
    raise RuntimeError("no free port in 61440-65535")


def test_run_over_two_processes_matches_one_process_on_two_devices(tmp_path):
    """A job of two processes scores the gates of one process on two devices. It runs under SLURM
    (its variables, set here for two tasks on this host), where `distributed.enabled=true` needs no
    address, count or rank: JAX reads them from the environment, and the run's own per-process
    choices (the log labels, the .hydra record of process 0 alone, the sample baselines of process 0)
    follow, and so do an ensemble's members (trained by both, saved and scored by process 0)."""
    cache = tmp_path / "cache"  # empty: process 0 generates the dataset, process 1 waits for it
    # 4 contexts: a number the 2 devices of the job divide, which process 0 alone must not shard over
    common = ["experiment=smoke", "model=[light_lstm,rf]", "data.num_contexts=4", f"data.cache_dir={cache}",
              "train.max_epochs=2", "model.light_lstm.members=2"]
    rcs, outs = two_processes(lambda pid: [sys.executable, "-m", "auvjax.run", *common, "distributed.enabled=true",
                                           f"hydra.run.dir={tmp_path / 'two'}"], env_of=slurm_env(free_slurm_job_id()))
    assert rcs == [0, 0], "\n".join(o[-3000:] for o in outs)
    ref = subprocess.run([sys.executable, "-m", "auvjax.run", *common, f"hydra.run.dir={tmp_path / 'one'}"], cwd=ROOT,
                         env=two_devices_env(), capture_output=True, text=True, timeout=300)
    assert ref.returncode == 0, ref.stderr[-3000:]
    two, one = (json.loads((tmp_path / k / "results.json").read_text()) for k in ("two", "one"))
    assert two["complete"] and two["config_hash"] == one["config_hash"]  # the setting is not part of the result
    for name in ("light_lstm", "rf"):
        for key in ("train_acc", "val_acc", "test_acc", "epochs", "test_confusion_matrix"):
            assert two["models"][name][key] == one["models"][name][key], (name, key)
    members = two["models"]["light_lstm"]["member_scores"]
    assert [m["seed"] for m in members] == [0, 1]
    for k in range(2):
        assert {key: members[k][key] for key in ("epochs", "val_acc", "test_acc")} == {
            key: one["models"]["light_lstm"]["member_scores"][k][key] for key in ("epochs", "val_acc", "test_acc")}
        history = f"history_light_lstm_member{k}.json"
        np.testing.assert_allclose(json.loads((tmp_path / "two" / history).read_text())["val_loss"],
                                   json.loads((tmp_path / "one" / history).read_text())["val_loss"], rtol=1e-6)
    assert "generated dataset" in outs[0] and "[process 1] reusing cached dataset" in outs[1]
    assert "training rf" in outs[0] and "training rf" not in outs[1]  # the sample baselines: process 0
    # its lines in the shared log say whose they are
    assert "[process 1] training light_lstm member 2 of 2 (seed 1)" in outs[1]
    # process 0 alone records the job's config and overrides in the shared folder
    assert "distributed.enabled=true" in (tmp_path / "two" / ".hydra" / "overrides.yaml").read_text()
    # the ensemble saved by process 0 loads in an ordinary process
    from auvjax.gate import load_ensemble

    ensemble = load_ensemble(tmp_path / "two" / "gates" / "light_lstm")
    assert len(ensemble.gates) == 2
    assert sum(g.num_params for g in ensemble.gates) == one["models"]["light_lstm"]["num_params"]
    # processes that would write to different folders stop with one line, before any work; here the
    # job is spelled out (address, count, rank), as off a cluster
    port = free_port()
    rcs, outs = two_processes(lambda pid: [
        sys.executable, "-m", "auvjax.run", *common, "distributed.enabled=true",
        f"distributed.coordinator_address=127.0.0.1:{port}", "distributed.num_processes=2",
        f"distributed.process_id={pid}", f"hydra.run.dir={tmp_path / f'apart{pid}'}"])
    assert rcs == [2, 2], "\n".join(o[-3000:] for o in outs)
    for out in outs:
        assert "processes of the job have different output folders" in out and "Traceback" not in out


def test_a_failure_of_process_0_alone_stops_the_others_with_one_line(tmp_path):
    """Process 0 makes the dataset while the others wait (auvjax.distributed.primary_alone): when
    it fails there, they stop at once and say why, instead of waiting for a peer that has gone."""
    blocked = tmp_path / "a_file"
    blocked.write_text("")

    def job(pid):  # only process 0's dataset cache cannot be written
        cache = blocked / "cache" if pid == 0 else tmp_path / "cache"
        return [sys.executable, "-m", "auvjax.run", "experiment=smoke", "model=[light_lstm]", "data.num_contexts=4",
                f"data.cache_dir={cache}", "distributed.enabled=true",
                f"distributed.coordinator_address=127.0.0.1:{port}", "distributed.num_processes=2",
                f"distributed.process_id={pid}", f"hydra.run.dir={tmp_path / 'run'}"]

    port = free_port()
    t0 = time.perf_counter()
    rcs, outs = two_processes(job, timeout=120)  # JAX's own heartbeat timeout alone is 100 s
    assert time.perf_counter() - t0 < 90
    assert rcs == [2, 2], "\n".join(o[-3000:] for o in outs)
    assert "auvjax: error: the dataset cache (data.cache_dir)" in outs[0] and "is not writable" in outs[0]
    assert ("auvjax: error: process 0 failed while making the dataset (ConfigError: the dataset cache "
            "(data.cache_dir)") in outs[1]
    assert all("Traceback" not in out for out in outs)


FAIL_IN_TRAINING = textwrap.dedent("""
    import functools, importlib, os, runpy, signal, sys
    module, path = sys.argv.pop(1), sys.argv.pop(1).split(".")  # what fails: auvjax.gate.train _metrics
    owner = functools.reduce(getattr, path[:-1], importlib.import_module(module))
    name = path[-1]
    target, calls = getattr(owner, name), []

    def second_call_fails(*args, **kwargs):  # in process 1 only, while both train
        calls.append(1)
        if len(calls) == 2 and "distributed.process_id=1" in sys.argv:
            if os.environ.get("AUVJAX_TEST_KILL"):  # killed outright (the OOM killer): no chance to post
                os.kill(os.getpid(), signal.SIGKILL)
            raise MemoryError("simulated: out of memory")
        return target(*args, **kwargs)

    setattr(owner, name, second_call_fails)
    sys.argv = ["auvjax.run", *sys.argv[1:]]
    runpy.run_module("auvjax.run", run_name="__main__", alter_sys=True)
    """)


@pytest.fixture(scope="module")
def dataset_cache(tmp_path_factory):
    """The failing jobs' dataset cache: the first job's process 0 makes the dataset, the later
    jobs read it (as a rerun would), and fail in training all the same."""
    return tmp_path_factory.mktemp("cache")


def failing_job(tmp_path, cache, module, attribute, *overrides):
    """``args_of(pid)`` of a two-process smoke job (its dataset in ``cache``) in which process 1
    fails at its second call of ``module``'s ``attribute`` (:data:`FAIL_IN_TRAINING`)."""
    script = tmp_path / "fail.py"
    script.write_text(FAIL_IN_TRAINING)
    port = free_port()
    return lambda pid: [sys.executable, str(script), module, attribute, "experiment=smoke", "model=[light_lstm]",
                        "data.num_contexts=4", f"data.cache_dir={cache}", "train.max_epochs=5",
                        "distributed.enabled=true", *overrides, f"distributed.coordinator_address=127.0.0.1:{port}",
                        "distributed.num_processes=2", f"distributed.process_id={pid}",
                        f"hydra.run.dir={tmp_path / 'run'}"]


@pytest.mark.parametrize("module, attribute", [
    # between two training steps: process 0 is in the next step's gloo all-reduce
    ("auvjax.gate.train", "_metrics"),
    # after the epoch's checkpoint is saved: process 0 is in orbax's barrier of the coordination
    # service, which alone would wait for JAX's heartbeat timeout (measured: 103 s, then a C++ abort)
    ("orbax.checkpoint", "CheckpointManager.wait_until_finished"),
])
def test_a_process_failing_in_joint_training_stops_the_job_at_once(tmp_path, dataset_cache, module, attribute):
    """Process 1 fails while both train: it ends at once (auvjax.distributed.leave_job)
    instead of waiting minutes in JAX's shutdown barrier, posts why, and process 0 stops on
    that post (or on its failed collective) and says so in one line."""
    t0 = time.perf_counter()
    rcs, outs = two_processes(failing_job(tmp_path, dataset_cache, module, attribute), timeout=200)
    assert time.perf_counter() - t0 < 90  # JAX's heartbeat timeout alone is 100 s, its shutdown barrier 300 s
    assert rcs == [2, 1], "\n".join(o[-3000:] for o in outs)
    assert "MemoryError: simulated: out of memory" in outs[1]  # the failing process: its own traceback
    assert "auvjax: error: another process of the job has stopped (" in outs[0] and "Traceback" not in outs[0]


def test_a_process_killed_outright_stops_the_others_after_the_heartbeat_timeout(tmp_path, dataset_cache):
    """A process killed with SIGKILL cannot post why it left: the others, in an orbax barrier,
    wait for the job service's heartbeat timeout (distributed.heartbeat_timeout_s; JAX's
    default of 100 s measured: 103 s), which then stops them."""
    job = failing_job(tmp_path, dataset_cache, "orbax.checkpoint", "CheckpointManager.wait_until_finished",
                      "distributed.heartbeat_timeout_s=5")
    t0 = time.perf_counter()
    rcs, outs = two_processes(job, timeout=200, env_of=lambda pid: {**os.environ, "AUVJAX_TEST_KILL": "1"})
    assert time.perf_counter() - t0 < 90  # with the default 100 s, the wait alone would be longer
    assert rcs[1] == -9 and rcs[0] != 0, "\n".join(o[-3000:] for o in outs)
    assert "heartbeat" in outs[0]  # the service names the cause


def test_a_bad_heartbeat_timeout_is_refused_before_the_job_starts():
    from auvjax.distributed import init_distributed
    from auvjax.errors import ConfigError

    for bad in (0, -3, 2.5, "10", True):
        with pytest.raises(ConfigError, match="heartbeat_timeout_s must be a whole number of seconds >= 1"):
            init_distributed("127.0.0.1:1", 2, 0, heartbeat_timeout_s=bad)


def test_only_process_0_of_a_job_writes_the_hydra_record(monkeypatch):
    """The processes share one folder; the others leave .hydra (config, overrides) to process 0."""
    import auvjax._cli  # noqa: F401  (registers the resolver, as every entry point does)
    from hydra import compose, initialize_config_dir

    monkeypatch.delenv("SLURM_PROCID", raising=False)
    monkeypatch.delenv("OMPI_COMM_WORLD_RANK", raising=False)

    def subdir(*overrides):
        with initialize_config_dir(version_base="1.3", config_dir=str(Path(ROOT) / "conf")):
            cfg = compose(config_name="config", overrides=list(overrides), return_hydra_config=True)
        return cfg.hydra.output_subdir

    on = "distributed.enabled=true"
    assert subdir() == ".hydra" and subdir("distributed.process_id=1") == ".hydra"  # not a job
    assert subdir(on, "distributed.process_id=0") == ".hydra" and subdir(on, "distributed.process_id=1") is None
    monkeypatch.setenv("SLURM_PROCID", "3")  # left to the cluster's environment
    assert subdir(on) is None and subdir() == ".hydra"
