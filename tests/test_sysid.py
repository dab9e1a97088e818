"""System identification: synthetic recovery, gradients, robustness, CLI outputs."""

import contextlib
import dataclasses
import json
import os
import subprocess
import sys

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from auvjax.contexts import context_table, stack_contexts
from auvjax.dynamics import planar_feature_weights
from auvjax.errors import ConfigError
from auvjax.inputs import draw_excitations
from auvjax.logs import Log, Run
from auvjax.provenance import describe, machine_info
from auvjax.simulate import simulate
from auvjax.sysid import (
    SysIdConfig,
    embed_planar,
    fit_equation_error,
    fit_simulation_error,
    make_parametrisation,
    make_windows,
    shift_commands,
    split_logs,
    ShootingLoss,
)
from auvjax.vehicle import load_vehicle, to_planar, vehicle_from_dict, vehicle_to_dict

from .conftest import ROOT, with_thruster_names

FAST = dict(damping="diagonal", linear_damping="diagonal", thruster_terms="quad", thrust_asymmetry=False,
            fit_directions=False, command_lead=0, progress=False)


def synthetic_log(planar, seconds=400.0, runs=3, noise=0.0, seed=0):
    """Runs simulated by the core simulator at 4 Hz, one excitation per run.

    Always 3 runs of 400 s are simulated (one compiled simulation for every test) and
    the first ``runs`` are cut to ``seconds``."""
    assert runs <= 3 and seconds <= 400.0
    params = stack_contexts(planar, context_table(1, 3))
    params = jax.tree.map(lambda x: jnp.repeat(x, 3, axis=0), params)
    exc = draw_excitations(seed, 3, 3, 400.0, amplitude=12.0, segment_s=100.0)
    sim = simulate(params, exc, 400.0, 4.0)
    T = int(round(seconds * 4.0)) + 1
    rng = np.random.default_rng(seed)
    out = []
    for k in range(runs):
        nu, nu_dot = sim.nu[k, :T], sim.nu_dot[k, :T]
        nu = nu + noise * rng.normal(size=nu.shape) * nu.std(0)
        acc = nu_dot + noise * rng.normal(size=nu.shape) * nu_dot.std(0)
        out.append(Run(k + 1, sim.t[:T], nu, sim.cmd[k, :T], acc))
    return Log(tuple(out), "synthetic", 0.25, ("th1", "th2", "th3"))


def perturbed(planar, factor):
    """The planar vehicle with every identifiable entry off by ``factor`` (M00 kept)."""
    M = np.asarray(planar.M).copy()
    M[1, 1] *= factor
    M[2, 2] *= factor
    t = planar.thrusters
    A = np.asarray(t.allocation).copy()
    A[2] *= factor
    return planar.replace(M=jnp.asarray(M), D=planar.D * factor, D_lin=planar.D_lin / factor,
                          thrusters=t.replace(k_quad=t.k_quad * factor, allocation=jnp.asarray(A)))


def identifiable(planar):
    return np.r_[np.diag(planar.M)[1:], [planar.D[i, i, i] for i in range(3)], np.diag(planar.D_lin),
                 planar.thrusters.k_quad, planar.thrusters.allocation[2]]


@contextlib.contextmanager
def compilations():
    """The names of JAX's tracing and compiling events inside the block (a list)."""
    names = []
    listener = lambda name, secs, **_: names.append(name) if name.startswith("/jax/core/compile") else None
    jax.monitoring.register_event_duration_secs_listener(listener)
    try:
        yield names
    finally:
        jax.monitoring.unregister_event_duration_listener(listener)


@pytest.fixture(scope="module")
def truth(planar):
    return planar


def test_equation_error_recovers_parameters_exactly_without_noise(truth):
    log = synthetic_log(truth, runs=2)
    param = make_parametrisation(SysIdConfig(**FAST), truth)
    th0 = param.init(perturbed(truth, 1.3))
    th, loss = fit_equation_error(log, param, th0, steps=200)
    got = identifiable(param.vehicle(th))
    np.testing.assert_allclose(got, identifiable(truth), rtol=1e-4)


def test_equation_error_recovers_asymmetric_thrusters(truth):
    """A vehicle whose thrusters push 40% less backwards: the reverse curves are recovered."""
    t = truth.thrusters
    asym = truth.replace(thrusters=t.replace(k_quad_reverse=0.6 * t.k_quad, k_lin_reverse=jnp.zeros(3)))
    log = synthetic_log(asym, runs=2)
    param = make_parametrisation(SysIdConfig(**{**FAST, "thrust_asymmetry": True}), truth)  # symmetric start
    th, _ = fit_equation_error(log, param, param.init(perturbed(truth, 1.3)), steps=200)
    got = param.vehicle(th)
    np.testing.assert_allclose(identifiable(got), identifiable(asym), rtol=1e-4)
    np.testing.assert_allclose(got.thrusters.k_quad_reverse, asym.thrusters.k_quad_reverse, rtol=1e-4)
    # the symmetric model cannot represent it
    sym = make_parametrisation(SysIdConfig(**FAST), truth)
    _, loss_sym = fit_equation_error(log, sym, sym.init(truth), steps=200)
    assert loss_sym > 1e-3


def test_simulation_error_fit_recovers_parameters_within_5_percent(truth):
    """The diffrax multiple-shooting fit alone, started 25% off, recovers the truth."""
    log = synthetic_log(truth, runs=3)
    cfg = SysIdConfig(**FAST, steps=50, learning_rate=0.03, window_s=20.0, window_stride_s=10.0,
                      refine_steps=10, patience=100)
    param = make_parametrisation(cfg, truth)
    th0 = param.init(perturbed(truth, 1.25))
    train, val = make_windows(log.select([1, 2]), 20.0, 10.0), make_windows(log.select([3]), 20.0, 10.0)
    scale = log.concat("nu").std(0)
    th, hist = fit_simulation_error(train, val, param, th0, cfg, scale)
    rel = np.abs(identifiable(param.vehicle(th)) / identifiable(truth) - 1)
    assert rel.max() < 0.05, rel
    assert hist.val_loss[-1] < 1e-3 * hist.val_loss[0]  # and the trajectories are reproduced


def test_equation_error_term_holds_the_fit_to_the_accelerations(truth):
    """``eq_weight`` adds the equation-error loss: noise-free, the truth still minimises both, and the
    combined Levenberg–Marquardt refinement recovers it from 25% off."""
    from auvjax.sysid import equation_error_residuals

    log = synthetic_log(truth, runs=3)
    cfg = SysIdConfig(**FAST, steps=0, learning_rate=0.03, window_s=20.0, window_stride_s=10.0,
                      refine_steps=30, eq_weight=1.0)  # no Adam: the refinement alone
    param = make_parametrisation(cfg, truth)
    eq = equation_error_residuals(log.select([1, 2]), param)
    assert float(jnp.mean(eq(param.init(truth)) ** 2)) < 1e-12
    train, val = make_windows(log.select([1, 2]), 20.0, 10.0), make_windows(log.select([3]), 20.0, 10.0)
    th, hist = fit_simulation_error(train, val, param, param.init(perturbed(truth, 1.25)), cfg,
                                    log.concat("nu").std(0), eq)
    assert hist.refined["accepted"]
    rel = np.abs(identifiable(param.vehicle(th)) / identifiable(truth) - 1)
    assert rel.max() < 0.01, rel


def test_noise_degrades_gracefully(truth):
    """With 5% sensor noise the equation-error fit stays within 25% (reported in the README)."""
    log = synthetic_log(truth, runs=2, noise=0.05, seed=3)
    param = make_parametrisation(SysIdConfig(**FAST), truth)
    th, _ = fit_equation_error(log, param, param.init(perturbed(truth, 1.3)), steps=200)
    rel = np.abs(identifiable(param.vehicle(th)) / identifiable(truth) - 1)
    assert rel.max() < 0.25, rel


def test_gradient_through_the_solve_matches_finite_differences(truth):
    log = synthetic_log(truth, runs=1, seconds=60.0)
    cfg = SysIdConfig(**{**FAST, "damping": "coupled", "linear_damping": "full",
                         "thruster_terms": "both", "thrust_asymmetry": True, "fit_directions": True})
    param = make_parametrisation(cfg, truth)
    th = param.init(perturbed(truth, 1.2))
    win = make_windows(log, 10.0, 10.0)
    loss = ShootingLoss.of(win, param, log.concat("nu").std(0), 1)
    f = jax.jit(loss.simulation_error)
    g = jax.grad(loss.simulation_error)(th)
    flat, unravel = jax.flatten_util.ravel_pytree(th)
    gflat = jax.flatten_util.ravel_pytree(g)[0]
    rng = np.random.default_rng(0)
    for _ in range(4):
        d = rng.normal(size=flat.shape)
        d /= np.linalg.norm(d)
        eps = 1e-5
        fd = (f(unravel(flat + eps * d)) - f(unravel(flat - eps * d))) / (2 * eps)
        assert float(gflat @ d) == pytest.approx(float(fd), rel=1e-5, abs=1e-10)


def test_diverging_steps_never_produce_nan_parameters(truth):
    log = synthetic_log(truth, runs=2, seconds=100.0)
    cfg = SysIdConfig(**FAST, steps=30, learning_rate=50.0, eval_every=5, refine="none")
    param = make_parametrisation(cfg, truth)
    win = make_windows(log, 20.0, 10.0)
    th, hist = fit_simulation_error(win, win, param, param.init(truth), cfg, log.concat("nu").std(0))
    assert all(np.isfinite(np.asarray(x)).all() for x in jax.tree.leaves(th))
    assert np.isfinite(float(ShootingLoss.of(win, param, log.concat("nu").std(0), 1).simulation_error(th)))


def short_fit(truth):
    """(windows, parametrisation, config, scale, θ0) of a 30-step Adam fit on 60 s of run 1."""
    log = synthetic_log(truth, runs=1, seconds=60.0)
    cfg = SysIdConfig(**FAST, steps=30, learning_rate=0.03, eval_every=5, refine="none")
    param = make_parametrisation(cfg, truth)
    return make_windows(log, 10.0, 10.0), param, cfg, log.concat("nu").std(0), param.init(perturbed(truth, 1.2))


def test_a_killed_simulation_error_fit_resumes_from_its_checkpoint_bit_for_bit(truth, tmp_path, monkeypatch, caplog):
    """The Adam loop saves its state at every evaluation; a fit stopped after its third save and
    run again ends with the uninterrupted fit's θ and history; a checkpoint of another fit is
    not resumed. The fits share their compiled programs (the windows are their arguments)."""
    import auvjax.sysid as sysid

    win, param, cfg, scale, th0 = short_fit(truth)
    th_a, hist_a = fit_simulation_error(win, win, param, th0, cfg, scale, checkpoint=tmp_path / "a.pkl")

    write, saves = sysid.write_pickle_atomic, []

    def killed_after_three(path, obj, **kwargs):
        write(path, obj, **kwargs)
        saves.append(obj["step"])
        if len(saves) == 3:
            raise KeyboardInterrupt

    with monkeypatch.context() as mp:
        mp.setattr(sysid, "write_pickle_atomic", killed_after_three)
        with pytest.raises(KeyboardInterrupt):
            fit_simulation_error(win, win, param, th0, cfg, scale, checkpoint=tmp_path / "b.pkl")
    assert saves == [5, 10, 15]
    # the compiled programs hold no data: the fits below, of the same shapes, compile nothing
    with compilations() as compiled, caplog.at_level("INFO", logger="auvjax"):
        th_b, hist_b = fit_simulation_error(win, win, param, th0, cfg, scale, checkpoint=tmp_path / "b.pkl")
    assert "resuming the simulation-error fit at step 15 of 30" in caplog.text
    assert hist_b.resumed["step"] == 15 and hist_a.resumed == {}
    for key in ("step", "train_loss", "val_loss"):
        assert getattr(hist_b, key) == getattr(hist_a, key), key
    assert hist_b.resumed["seconds"] == hist_b.seconds[2] <= hist_b.seconds[3]  # the killed run's time counted
    for a, b in zip(jax.tree.leaves(th_a), jax.tree.leaves(th_b), strict=True):
        np.testing.assert_array_equal(np.asarray(a), np.asarray(b))
    # a fit that ran to its end and finds its own checkpoint takes no step more (nothing compiled)
    th_again, hist_again = fit_simulation_error(win, win, param, th0, cfg, scale, checkpoint=tmp_path / "a.pkl")
    assert hist_again.step == hist_a.step and hist_again.resumed["step"] == 30
    for a, b in zip(jax.tree.leaves(th_a), jax.tree.leaves(th_again), strict=True):
        np.testing.assert_array_equal(np.asarray(a), np.asarray(b))
    # another fit's checkpoint (here: one of 30 Adam steps, for a fit of none) is said and not resumed
    caplog.clear()
    with caplog.at_level("INFO", logger="auvjax"):
        th_c, hist_c = fit_simulation_error(win, win, param, th0, dataclasses.replace(cfg, steps=0), scale,
                                            checkpoint=tmp_path / "b.pkl")
    assert "holds the checkpoint of another fit" in caplog.text and "resuming" not in caplog.text
    assert hist_c.resumed == {} and hist_c.step == [] and th_c is th0
    # another run's windows, of the same shapes, run the same programs
    other = make_windows(synthetic_log(truth, runs=2, seconds=60.0).select([2]), 10.0, 10.0)
    assert other.nu.shape == win.nu.shape and not np.array_equal(other.nu, win.nu)
    with compilations() as compiled_d:
        th_d, _ = fit_simulation_error(other, other, param, th0, cfg, scale)
    assert compiled == compiled_d == []
    assert not all(np.array_equal(a, b) for a, b in zip(jax.tree.leaves(th_a), jax.tree.leaves(th_d)))


def test_the_refinements_lower_the_held_out_loss_or_are_rejected_and_compile_once(truth):
    """After Adam, Levenberg–Marquardt or L-BFGS (``sysid.refine``) is kept only where it lowers
    the held-out loss; a refinement of other windows of the same shapes compiles nothing."""
    win, param, cfg, scale, th0 = short_fit(truth)
    other = make_windows(synthetic_log(truth, runs=2, seconds=60.0).select([2]), 10.0, 10.0)
    th_adam, hist_adam = fit_simulation_error(win, win, param, th0, cfg, scale)
    for method in ("lm", "lbfgs"):
        refined = dataclasses.replace(cfg, refine=method, refine_steps=5)
        th, hist = fit_simulation_error(win, win, param, th0, refined, scale)
        r = hist.refined
        assert r["method"] == method and np.isfinite(r["val_loss"])
        assert r["accepted"] == (r["val_loss"] < min(hist_adam.val_loss))
        assert hist.val_loss[-1] == (r["val_loss"] if r["accepted"] else min(hist_adam.val_loss))
        if not r["accepted"]:  # θ is Adam's best
            for a, b in zip(jax.tree.leaves(th), jax.tree.leaves(th_adam), strict=True):
                np.testing.assert_array_equal(np.asarray(a), np.asarray(b))
        with compilations() as compiled:
            fit_simulation_error(other, other, param, th0, refined, scale)
        assert compiled == [], method


def test_a_checkpoint_whose_optimiser_state_has_another_structure_is_not_resumed(truth, tmp_path, caplog):
    """A checkpoint with this fit's key but an optimiser state of another structure (as another
    optax version would save) is said and fitted over from the start, not resumed into."""
    import auvjax.sysid as sysid

    win, param, cfg, scale, th0 = short_fit(truth)
    path = tmp_path / "fit.pkl"
    th_a, hist_a = fit_simulation_error(win, win, param, th0, cfg, scale, checkpoint=path)
    saved = sysid.read_pickle(path)
    assert saved["step"] == 30
    sysid.write_pickle_atomic(path, {**saved, "step": 5, "state": (saved["state"], ())})
    with caplog.at_level("INFO", logger="auvjax"):
        th_b, hist_b = fit_simulation_error(win, win, param, th0, cfg, scale, checkpoint=path)
    assert "holds an optimiser state of another structure" in caplog.text and "resuming" not in caplog.text
    assert hist_b.resumed == {} and hist_b.step == hist_a.step == [5, 10, 15, 20, 25, 30]
    for a, b in zip(jax.tree.leaves(th_a), jax.tree.leaves(th_b), strict=True):
        np.testing.assert_array_equal(np.asarray(a), np.asarray(b))
    assert sysid.read_pickle(path)["state"].__class__ is saved["state"].__class__  # this fit's own saves


def test_shift_commands_stays_inside_runs(truth):
    log = synthetic_log(truth, runs=2, seconds=20.0)
    shifted = shift_commands(log, 2)
    assert len(shifted.runs[0]) == len(log.runs[0]) - 2
    np.testing.assert_array_equal(shifted.runs[1].cmd[0], log.runs[1].cmd[2])
    np.testing.assert_array_equal(shifted.runs[1].nu[0], log.runs[1].nu[0])


def test_a_window_bias_adds_a_constant_acceleration(truth):
    """``bias=0`` is the plain model; with zero weights ν(t) = ν₀ + b t, per window."""
    from auvjax.sysid import simulate_windows_jit as sim

    win = make_windows(synthetic_log(truth, runs=1, seconds=40.0), 10.0, 10.0)
    W = jnp.asarray(planar_feature_weights(truth))
    nu0, cmd = jnp.asarray(win.nu[:, 0]), jnp.asarray(win.cmd)
    b = np.arange(3 * len(win.start), dtype=float).reshape(-1, 3) * 1e-3
    np.testing.assert_array_equal(sim(W, nu0, cmd, dt=win.dt, bias=jnp.zeros_like(nu0)), sim(W, nu0, cmd, dt=win.dt))
    ramp = sim(jnp.zeros_like(W), nu0, cmd, dt=win.dt, bias=jnp.asarray(b))
    t = np.arange(cmd.shape[1]) * win.dt
    np.testing.assert_allclose(ramp, win.nu[:, :1] + b[:, None] * t[None, :, None], rtol=1e-12, atol=1e-14)


def test_one_model_per_window_equals_each_window_solved_with_its_own_model(truth):
    """W (N, 3, f) gives window n the trajectory of W[n] on its own: the stacked windows
    do not mix (the multi-context forward model relies on it)."""
    from auvjax.sysid import simulate_windows_jit as sim  # jitted: one compile for all the single windows

    win = make_windows(synthetic_log(truth, runs=1, seconds=40.0), 10.0, 10.0)
    W = np.asarray(planar_feature_weights(truth))
    Ws = jnp.asarray(W[None] * (1.0 + 0.2 * np.arange(len(win.start)))[:, None, None])
    nu0, cmd = jnp.asarray(win.nu[:, 0]), jnp.asarray(win.cmd)
    got = sim(Ws, nu0, cmd, dt=win.dt)
    for n in range(len(win.start)):
        one = sim(Ws[n], nu0[n:n + 1], cmd[n:n + 1], dt=win.dt)[0]
        np.testing.assert_allclose(got[n], one, rtol=1e-12, atol=1e-14)
    assert not np.allclose(got[0], sim(Ws[1], nu0[:1], cmd[:1], dt=win.dt)[0])
    with pytest.raises(ValueError, match="one weight matrix per window"):
        sim(Ws[:1], nu0, cmd, dt=win.dt)


def test_free_simulations_of_several_logs_equal_one_log_at_a_time(truth):
    """One batched solve per model gives each log's own result; logs of another sample
    period (other window lengths) are solved apart."""
    from auvjax.sysid import free_simulation, free_simulations

    log = synthetic_log(truth, runs=3, seconds=100.0)
    r = log.runs[2]
    slow = Log((Run(3, r.t[::2], r.nu[::2], r.cmd[::2], r.nu_dot[::2]),), "half rate", 0.5, log.command_columns)
    W = np.asarray(planar_feature_weights(truth))
    logs = [log.select([1, 2]), log.select([3]), slow]
    got = free_simulations([W, 1.01 * W], logs)
    for i, Wi in enumerate([W, 1.01 * W]):
        for j, one in enumerate(logs):
            nrmse, win, sim = free_simulation(Wi, one)
            np.testing.assert_allclose(got[i][j][2], sim, rtol=1e-12, atol=1e-14)
            np.testing.assert_array_equal(got[i][j][1].nu, win.nu)
            assert got[i][j][0] == pytest.approx(nrmse, rel=1e-10)


def test_identified_vehicle_round_trips_through_yaml(truth, vehicle):
    v = embed_planar(perturbed(truth, 1.1), vehicle, "fitted")
    again = vehicle_from_dict(vehicle_to_dict(v))
    np.testing.assert_allclose(planar_feature_weights(to_planar(again)),
                               planar_feature_weights(perturbed(truth, 1.1)), rtol=1e-10, atol=1e-12)


def test_identify_cli_writes_its_outputs(truth, tmp_path):
    log = synthetic_log(truth, runs=3, seconds=200.0, noise=0.01)
    csv = tmp_path / "log.csv"
    with csv.open("w") as fh:
        fh.write(",".join(["run", "u", "v", "r", "th1", "th2", "th3", "udot", "vdot", "rdot"]) + "\n")
        for r in log.runs:
            for k in range(len(r)):
                fh.write(",".join(str(x) for x in [r.run_id, *r.nu[k], *r.cmd[k], *r.nu_dot[k]]) + "\n")
    out = tmp_path / "out"
    cmd = [sys.executable, "-m", "auvjax.identify", f"sysid.data={csv}", "sysid.fit_runs=[1,2]",
           "sysid.eval_runs=[3]", "sysid.steps=20", "sysid.refine=none", "sysid.eq_steps=30",
           "sysid.progress=false", f"hydra.run.dir={out}",
           # the smallest model: the CLI's outputs are checked here, the estimators above
           "sysid.damping=diagonal", "sysid.linear_damping=diagonal", "sysid.thruster_terms=quad",
           "sysid.thrust_asymmetry=false", "sysid.fit_directions=false"]
    xla = tmp_path / "xla"  # its own persistent compilation cache, to look into
    r = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, timeout=600,
                       env={**os.environ, "JAX_COMPILATION_CACHE_DIR": str(xla)})
    assert r.returncode == 0, r.stderr[-3000:]
    # the fit's programs are kept for the next run (no equinox host callback in them)
    assert list(xla.glob("jit_step-*-cache")) and list(xla.glob("jit_simulate_windows-*-cache"))
    report = json.loads((out / "report.json").read_text())
    for split in ("train", "eval"):
        assert set(report[split]["nrmse_sim_30s"]) == {"u", "v", "r"}
        assert set(report[split]["nrmse_accel"]) == {"u", "v", "r"}
    assert report["eval"]["nrmse_sim_30s"]["u"] < 0.3
    assert "equation_error" in report and "linear_regression" in report
    assert report["machine"] == machine_info()  # what made it (a rerun elsewhere need not repeat it bit for bit)
    assert f"on {describe()}" in r.stdout + r.stderr  # and the log says so
    header = (out / "eval_predictions.csv").read_text().splitlines()[0]
    assert header == "run,window,step,u,v,r,u_sim,v_sim,r_sim"
    assert (out / "fit.png").stat().st_size > 10_000
    v = load_vehicle(out / "vehicle.yaml")  # loadable as conf/vehicle/<name>.yaml
    assert v.name == "dagon"
    assert not (out / "checkpoints").exists()  # the fit's progress, kept while it ran
    # the same command again in the same folder: the finished identification is skipped, its outputs kept
    report_bytes = (out / "report.json").read_bytes()
    again = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert again.returncode == 0 and "it already holds this identification" in again.stdout + again.stderr
    assert (out / "report.json").read_bytes() == report_bytes and "identifying" not in again.stdout + again.stderr
    from auvjax.identify import identification_key

    scfg, prior = SysIdConfig(fit_runs=[1, 2], eval_runs=[3]), load_vehicle("dagon_provisional")
    key = identification_key(scfg, [csv], prior)
    assert report["config_hash"] != key  # (the CLI's settings differ from these)
    assert identification_key(dataclasses.replace(scfg, progress=False), [csv], prior) == key
    assert identification_key(dataclasses.replace(scfg, steps=7), [csv], prior) != key
    moved = tmp_path / "moved.csv"  # the same bytes elsewhere: the same identification
    moved.write_bytes(csv.read_bytes())
    assert identification_key(dataclasses.replace(scfg, data=str(moved)), [moved], prior) == key
    moved.write_bytes(csv.read_bytes() + csv.read_bytes().splitlines(keepends=True)[-1])  # one sample more
    assert identification_key(scfg, [moved], prior) != key
    bad = subprocess.run([*cmd[:3], "sysid.data=/nonexistent.csv", f"hydra.run.dir={out}"], cwd=ROOT,
                         capture_output=True, text=True, timeout=300)
    assert bad.returncode == 2 and "no such log file" in bad.stderr and "Traceback" not in bad.stderr
    bad = subprocess.run([*cmd[:3], "+notes=x", f"hydra.run.dir={out}"], cwd=ROOT, capture_output=True, text=True,
                         timeout=300)  # (an unknown top-level key: accepted, and ignored, before session 55)
    assert bad.returncode == 2 and "Key 'notes' not in 'RunSchema'" in bad.stderr


def test_identify_cli_reads_the_commands_of_a_vehicle_with_thrusters_of_its_own(vehicle, tmp_path):
    """A user's vehicle: four thrusters with names of their own. The log's command columns are
    named after the prior's thrusters, and the identified vehicle keeps the names; the log's
    own names of other columns are given by ``sysid.columns``."""
    import yaml

    names = ["port", "stbd", "bow", "stern"]
    own = vehicle_to_dict(vehicle)
    own["thrusters"].append({**own["thrusters"][2], "position": [0.5, 0.0, 0.0]})  # a second lateral one
    for t, name in zip(own["thrusters"], names):
        t["name"] = name
    prior = tmp_path / "own.yaml"
    prior.write_text(yaml.safe_dump({**own, "name": "own"}))
    planar = to_planar(load_vehicle(prior))
    params = jax.tree.map(lambda x: jnp.repeat(x, 3, axis=0), stack_contexts(planar, context_table(1, 4)))
    sim = simulate(params, draw_excitations(0, 3, 4, 150.0, amplitude=12.0, segment_s=50.0), 150.0, 4.0)
    csv = tmp_path / "log.csv"
    with csv.open("w") as fh:  # other column order than the vehicle's, a column nothing reads, two names of its own
        fh.write(",".join(["trial", *names[::-1], "surge", "v", "r", "udot", "vdot", "rdot", "mode"]) + "\n")
        for k in range(3):
            for i in range(sim.t.shape[0]):
                row = [k + 1, *np.asarray(sim.cmd[k, i])[::-1], *np.asarray(sim.nu[k, i]),
                       *np.asarray(sim.nu_dot[k, i])]
                fh.write(",".join(str(x) for x in row) + ",hover\n")
    out = tmp_path / "out"
    cmd = [sys.executable, "-m", "auvjax.identify", f"sysid.data={csv}", "sysid.fit_runs=[1,2]",
           "sysid.eval_runs=[3]", "sysid.steps=10", "sysid.refine=none", "sysid.eq_steps=30",
           "sysid.progress=false", "sysid.columns={run: trial, u: surge}", f"hydra.run.dir={out}",
           *(f"sysid.{k}={str(v).lower()}"
           for k, v in FAST.items() if k != "progress")]
    r = subprocess.run([*cmd, f"sysid.prior={prior}"], cwd=ROOT, capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr[-3000:]
    # no sysid.name: the default's (Dagon's) name, said in a warning line
    assert "named 'dagon' (sysid.name's default, Dagon's) though the prior is 'own'" in r.stdout + r.stderr
    report = json.loads((out / "report.json").read_text())
    assert max(report["equation_error"]["eval"]["nrmse_sim_30s"].values()) < 0.01  # noise-free: exact
    identified = load_vehicle(out / "vehicle.yaml")
    assert identified.name == "dagon" and identified.thruster_names == tuple(names)
    np.testing.assert_allclose(to_planar(identified).thrusters.k_quad, planar.thrusters.k_quad, rtol=1e-3)
    # with the default prior (th1-th3) the log lacks those columns, and the message names just them
    bad = subprocess.run([*cmd, f"hydra.run.dir={tmp_path / 'bad'}"], cwd=ROOT, capture_output=True,
                         text=True, timeout=300)
    assert bad.returncode == 2 and "Traceback" not in bad.stderr
    assert "missing required column(s) ['th1', 'th2', 'th3']" in bad.stderr


def test_a_log_whose_command_columns_are_not_the_priors_thrusters_is_said(truth, vehicle, caplog):
    from auvjax.sysid import check_log_commands

    log = synthetic_log(truth, runs=1, seconds=10.0)  # columns th1 th2 th3
    named = vehicle_from_dict(with_thruster_names(vehicle, "abc"))
    d = vehicle_to_dict(vehicle)
    with caplog.at_level("WARNING", logger="auvjax"):
        check_log_commands(log, vehicle)
        assert caplog.text == ""
        check_log_commands(log, named)
    assert "the log's command columns ['th1', 'th2', 'th3'] are not the prior's thruster names ['a', 'b', 'c']" \
        in caplog.text
    four = vehicle_from_dict({**d, "thrusters": [*d["thrusters"], {**d["thrusters"][0], "name": "th4"}]})
    with pytest.raises(ConfigError, match="prior vehicle has 4 thrusters, the log 3 command columns"):
        check_log_commands(log, four)


def test_config_validation():
    with pytest.raises(Exception, match="damping"):
        SysIdConfig(damping="magic").validate()
    with pytest.raises(Exception, match="eq_weight"):
        SysIdConfig(eq_weight=-1.0).validate()
    for key, value, message in (("steps", -3, ">= 0, got -3"), ("refine_steps", -1, ">= 0"), ("eq_steps", -1, ">= 0"),
                                ("max_command_lead", -1, ">= 0"), ("patience", 0, ">= 1, got 0")):
        with pytest.raises(ConfigError, match=f"sysid.{key} must be {message}"):
            SysIdConfig(**{key: value}).validate()
    SysIdConfig(steps=0, refine_steps=0).validate()  # no simulation-error steps: allowed
    assert dataclasses.asdict(SysIdConfig())["window_s"] == 20.0


def test_the_runs_split_never_lets_the_eval_runs_steer_the_fit(caplog):
    runs = tuple(Run(k, np.arange(8) * 0.25, np.zeros((8, 3)), np.zeros((8, 3)), None) for k in range(1, 7))
    log = Log(runs, "six runs", 0.25, ("th1", "th2", "th3"))
    with caplog.at_level("WARNING", logger="auvjax"):  # no unseen run: the eval split is the val run, said so
        _, val, ev = split_logs(log, None, SysIdConfig(fit_runs=[1, 2, 3, 4, 5], eval_runs=[]))
    assert ev.run_ids == val.run_ids == [5] and "no unseen run to evaluate on" in caplog.text
    caplog.clear()
    train, val, ev = split_logs(log, None, SysIdConfig(fit_runs=[1, 2, 3, 4, 5], eval_runs=[6]))
    assert (train.run_ids, val.run_ids, ev.run_ids) == ([1, 2, 3, 4], [5], [6])
    train, val, _ = split_logs(log, None, SysIdConfig(fit_runs=[1, 2, 3, 4, 5], val_runs=[2], eval_runs=[6]))
    assert (train.run_ids, val.run_ids) == ([1, 3, 4, 5], [2])
    with pytest.raises(ConfigError, match=r"sysid.val_runs \[6\] are not among the fit runs"):
        split_logs(log, None, SysIdConfig(fit_runs=[1, 2, 3, 4, 5], val_runs=[6], eval_runs=[6]))
    with pytest.raises(ConfigError, match=r"runs \[5\] are both fitted and evaluated"):
        split_logs(log, None, SysIdConfig(fit_runs=[1, 2, 3, 4, 5], eval_runs=[5]))
    # sysid.eval_data naming the fitted log itself is held to the same rule
    with pytest.raises(ConfigError, match=r"runs \[1, 2, 3, 4, 5\] are both fitted and evaluated \(sysid.eval_data"):
        split_logs(log, log, SysIdConfig(fit_runs=[1, 2, 3, 4, 5], eval_runs=None))
    assert split_logs(log, log, SysIdConfig(fit_runs=[1, 2, 3, 4, 5], eval_runs=[6]))[2].run_ids == [6]
    other = Log(runs, "another vehicle's log", 0.25, ("th1", "th2", "th3"))
    _, _, ev = split_logs(log, other, SysIdConfig(fit_runs=[1, 2, 3, 4, 5], eval_runs=None))
    assert ev.run_ids == [1, 2, 3, 4, 5, 6]  # another file's runs 1-5 are other runs


def test_a_thruster_that_pushes_nothing_in_the_plane_is_kept_as_the_prior_has_it(truth, vehicle, caplog):
    """A vertical thruster (a 6-DOF vehicle's heave thruster) gives no surge, sway or yaw force:
    the planar fit leaves it out, so a prior of Dagon plus one identifies exactly what Dagon's
    prior does, the log need not hold its command, and the identified vehicle keeps it as the
    prior has it (before: it was fitted as a surge thruster and written so). A prior of such
    thrusters only is refused; a thruster that pushes in the plane and in heave is said."""
    from auvjax.sysid import identify
    from auvjax.vehicle import command_names, select_thrusters

    d = vehicle_to_dict(vehicle)
    lift = {"name": "lift", "position": [0.1, 0.0, 0.0], "direction": [0.0, 0.0, 1.0], "k_quad": 0.02,
            "k_lin": 0.1, "command_limit": 10.0}
    four = vehicle_from_dict({**d, "name": "four", "thrusters": [*d["thrusters"], lift]})
    log = synthetic_log(truth, runs=3, seconds=100.0)
    cfg = SysIdConfig(**FAST, steps=10, refine="none", eq_steps=30, fit_runs=[1, 2], eval_runs=[3])
    three = identify(log, vehicle, cfg)
    with_lift = identify(log, four, cfg)
    assert command_names(with_lift.vehicle) == ("th1", "th2", "th3", "lift")
    assert with_lift.report["eval"] == three.report["eval"]
    got = to_planar(with_lift.vehicle)
    np.testing.assert_array_equal(planar_feature_weights(select_thrusters(got, [0, 1, 2])),
                                  planar_feature_weights(to_planar(three.vehicle)))
    for field in ("allocation", "k_quad", "k_lin", "command_limit"):
        np.testing.assert_array_equal(np.asarray(getattr(with_lift.vehicle.thrusters, field))[..., 3],
                                      np.asarray(getattr(four.thrusters, field))[..., 3])
    # a log with the lift thruster's command too: the same fit
    cmd4 = lambda r: np.c_[r.cmd, np.zeros(len(r))]  # noqa: E731
    log4 = Log(tuple(dataclasses.replace(r, cmd=cmd4(r)) for r in log.runs), "synthetic", 0.25,
               ("th1", "th2", "th3", "lift"))
    assert identify(log4, four, cfg).report["eval"] == three.report["eval"]
    up = {**d, "thrusters": [{**lift, "name": f"up{j}", "position": [0.1 * j, 0, 0]} for j in range(3)]}
    with pytest.raises(ConfigError, match=r"none of its thrusters \['up0', 'up1', 'up2'\] gives surge, sway or yaw"):
        identify(log, vehicle_from_dict(up), cfg)
    # thrusters mounted above or below the origin: their roll and pitch moments are kept
    z = np.array([0.15, -0.1, 0.05])
    low = [{**t, "position": [*t["position"][:2], float(h)]} for t, h in zip(d["thrusters"], z)]
    mounted = identify(log, vehicle_from_dict({**d, "thrusters": low}), cfg)
    assert mounted.report["eval"] == three.report["eval"]
    again = vehicle_from_dict(vehicle_to_dict(mounted.vehicle))  # (through the YAML schema)
    np.testing.assert_allclose([t["position"][2] for t in vehicle_to_dict(again)["thrusters"]], z, atol=1e-12)
    np.testing.assert_allclose(planar_feature_weights(to_planar(again)),
                               planar_feature_weights(to_planar(three.vehicle)), rtol=1e-10, atol=1e-12)
    A = np.asarray(again.thrusters.allocation)
    np.testing.assert_allclose(A[3:5], np.stack([-z * A[1], z * A[0]]), atol=1e-12)  # K = -z e_y, M = z e_x
    assert not np.any(np.asarray(three.vehicle.thrusters.allocation)[2:5])  # (Dagon's prior: z = 0)
    tilted = {**d, "thrusters": [{**d["thrusters"][0], "direction": [0.8, 0.0, 0.6]}, *d["thrusters"][1:]]}
    with caplog.at_level("WARNING", logger="auvjax"):
        identify(log, vehicle_from_dict(tilted), dataclasses.replace(cfg, steps=1))
    assert "thrusters ['th1'] of the prior also push in heave" in caplog.text
    assert "reaches" not in caplog.text  # (the log is in SI units, its commands within the limits)
    deg = Log(tuple(dataclasses.replace(r, nu=r.nu * [1, 1, 180 / np.pi]) for r in log.runs), "deg.csv", 0.25,
              log.command_columns)
    with caplog.at_level("WARNING", logger="auvjax"):
        identify(deg, vehicle, dataclasses.replace(cfg, steps=1))
    assert "deg.csv: r reaches" in caplog.text and "in deg/s?" in caplog.text


def test_the_command_lead_is_found_with_or_without_logged_accelerations(truth, vehicle):
    """Commands logged 2 samples after the motion responds to them (the Dagon logs' offset):
    ``command_lead=auto`` finds the 2 on logged accelerations and on central differences of the
    velocities alike (before session 56 a log without accelerations got lead 0, untried)."""
    from auvjax.sysid import choose_command_lead, identify

    log = synthetic_log(truth, runs=3, seconds=200.0)
    late = lambda r, acc: dataclasses.replace(r, cmd=np.r_[r.cmd[:1], r.cmd[:1], r.cmd[:-2]],  # noqa: E731
                                              nu_dot=r.nu_dot if acc else None)
    for acc in (True, False):
        lagged = Log(tuple(late(r, acc) for r in log.runs), "lagged", 0.25, log.command_columns)
        lead, scores = choose_command_lead(lagged.select([1, 2]), lagged.select([3]), 4)
        assert lead == 2 and scores[2] < 0.2 * min(scores[0], scores[4]), scores
    cfg = SysIdConfig(**{**FAST, "command_lead": "auto"}, max_command_lead=4, steps=1, refine="none", eq_steps=5,
                      fit_runs=[1, 2], eval_runs=[3])
    assert identify(lagged, vehicle, cfg).report["command_lead"]["samples"] == 2
