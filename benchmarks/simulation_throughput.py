"""Batched simulation throughput: auvjax against NumPy and SciPy peers, in one process.

    python benchmarks/simulation_throughput.py --contexts 1 10 100 1000 --sim-seconds 40000 \
        --json benchmarks/results/simulation_throughput.json

Implementations (same planar model, same parameters, same excitation):

* ``auvjax``: the default fixed-step Tsit5 (3 steps per sample), one jitted call per chunk
  over all contexts (contexts along the vector lanes); median of ``--repeats`` runs.
* ``auvjax_rk4``: the same path with classic RK4, 5 steps per sample (similar error).
* ``numpy_rk4``: RK4 (5 steps per sample) vectorised across contexts with NumPy.
* ``scipy_solve_ivp``: a per-context loop of ``scipy.integrate.solve_ivp`` (RK45) over
  the model written in NumPy: what most users would write.

The peers are slow, so they run on fewer simulated seconds (``--peer-seconds``) and
are compared per sample. ``rel_err`` is the relative RMS error of (u, v, r) against a
float64 diffrax Dopri8 solve at rtol = atol = 1e-12, over the first
``--ref-contexts`` contexts and ``--ref-seconds`` seconds of every case.
"""

from __future__ import annotations

import _host_devices  # noqa: F401  (before jax: --devices N host devices)
import argparse
import json
import time
from pathlib import Path

import jax
import numpy as np

from auvjax.contexts import context_table, stack_contexts
from auvjax.inputs import draw_excitations
from auvjax.provenance import made_by
from auvjax.simulate import simulate
from auvjax.vehicle import load_vehicle, to_planar


def numpy_model(params, exc):
    """The planar model in plain NumPy, vectorised over contexts: returns f(t, y) -> dy."""
    M = np.asarray(params.M)
    Minv = np.linalg.inv(M)
    D, D_lin = np.asarray(params.D), np.asarray(params.D_lin)
    A = np.asarray(params.thrusters.allocation)
    thr = params.thrusters
    kq, kl, g = (np.asarray(x) for x in (thr.k_quad, thr.k_lin, thr.gain))
    asymmetric = thr.asymmetric
    if asymmetric:
        kqr, klr = np.asarray(thr.k_quad_reverse), np.asarray(thr.k_lin_reverse)
    amp, period, phase0 = (np.asarray(x) for x in (exc.amplitude, exc.period, exc.phase0))
    seg_len = exc.segment_s

    def f(t, y):
        seg = np.minimum(int(t // seg_len), period.shape[1] - 1)
        n = amp * np.sin(phase0[:, seg] + 2 * np.pi * (t - seg * seg_len) / period[:, seg])
        if asymmetric:  # (no np.where for symmetric thrusters: the peer stays as fast as it was)
            fwd = n >= 0
            thrust = g * (np.where(fwd, kq, kqr) * n * np.abs(n) + np.where(fwd, kl, klr) * n)
        else:
            thrust = g * (kq * n * np.abs(n) + kl * n)
        tau = np.einsum("cij,cj->ci", A, thrust)
        nu = y[:, :3]
        Mnu = np.einsum("cij,cj->ci", M, nu)
        u, v, r = nu[:, 0], nu[:, 1], nu[:, 2]
        cor = np.stack([-Mnu[:, 1] * r, Mnu[:, 0] * r, Mnu[:, 1] * u - Mnu[:, 0] * v], -1)
        Dn = np.einsum("ci,cijk->cjk", np.abs(nu), D) + D_lin
        damp = np.einsum("cij,cj->ci", Dn, nu)
        nu_dot = np.einsum("cij,cj->ci", Minv, tau - cor - damp)
        psi = y[:, 5]
        kin = np.stack([np.cos(psi) * u - np.sin(psi) * v, np.sin(psi) * u + np.cos(psi) * v, r], -1)
        return np.concatenate([nu_dot, kin], -1)

    return f


def numpy_rk4(params, exc, seconds, substeps):
    f = numpy_model(params, exc)
    C = np.asarray(params.M).shape[0]
    y = np.zeros((C, 6))
    out = np.empty((C, seconds, 6))
    h = 1.0 / substeps
    for k in range(seconds):
        out[:, k] = y
        for j in range(substeps):
            t = k + j * h
            k1 = f(t, y)
            k2 = f(t + h / 2, y + h / 2 * k1)
            k3 = f(t + h / 2, y + h / 2 * k2)
            k4 = f(t + h, y + h * k3)
            y = y + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    return out


def scipy_loop(params, exc, seconds, contexts):
    from scipy.integrate import solve_ivp

    out = np.empty((contexts, seconds, 6))
    for c in range(contexts):
        one_p = jax.tree.map(lambda x: np.asarray(x)[c:c + 1], params)
        one_e = jax.tree.map(lambda x: np.asarray(x)[c:c + 1], exc)
        f = numpy_model(one_p, one_e)
        sol = solve_ivp(lambda t, y: f(t, y[None])[0], (0.0, seconds - 1.0), np.zeros(6),
                        method="RK45", t_eval=np.arange(seconds, dtype=float), rtol=1e-7, atol=1e-9)
        out[c] = sol.y.T
    return out


def rel_err(nu, ref):
    return float(np.sqrt(((nu - ref) ** 2).sum() / (ref**2).sum()))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--contexts", type=int, nargs="+", default=[1, 10, 100, 1000])
    ap.add_argument("--sim-seconds", type=int, default=40_000)
    ap.add_argument("--peer-seconds", type=int, default=1000, help="simulated seconds for the NumPy/SciPy peers")
    ap.add_argument("--scipy-contexts", type=int, default=2)
    ap.add_argument("--ref-contexts", type=int, default=100,
                    help="contexts scored against the reference (all of a case up to this many)")
    ap.add_argument("--ref-seconds", type=int, default=1000)
    ap.add_argument("--vehicle", default="dagon_provisional")
    ap.add_argument("--devices", type=int, default=1,
                    help="host devices (one per core); contexts are sharded over them")
    ap.add_argument("--repeats", type=int, default=3,
                    help="timed auvjax runs per case; run_s is their median (this machine is noisy)")
    ap.add_argument("--json", type=Path, default=None)
    args = ap.parse_args()

    planar = to_planar(load_vehicle(args.vehicle))
    C_max = max(args.contexts)
    specs = context_table(C_max, planar.thrusters.num_thrusters, seed=0)
    all_params = stack_contexts(planar, specs)
    all_exc = draw_excitations(0, C_max, planar.thrusters.num_thrusters, args.sim_seconds, amplitude=12.0)
    take = lambda tree, c: jax.tree.map(lambda x: np.asarray(x)[:c], tree)  # noqa: E731

    R = min(args.ref_contexts, C_max)
    ref_p, ref_e = take(all_params, R), take(all_exc, R)
    ref = simulate(ref_p, ref_e, args.ref_seconds, 1.0, solver="dopri8", adaptive=True,
                   rtol=1e-12, atol=1e-12).nu

    cases = []

    def record(impl, contexts, seconds, compile_s, run_s, err, runs=None):
        samples = contexts * seconds
        case = {"impl": impl, "contexts": contexts, "sim_seconds": seconds, "samples": samples,
                "compile_s": round(compile_s, 4), "run_s": round(run_s, 4),
                "samples_per_s": samples / run_s, "rel_err": err}
        if runs is not None:  # run_s is their median
            case["runs_s"] = [round(x, 4) for x in runs]
        cases.append(case)
        print(f"{impl:16s} C={contexts:5d} T={seconds:6d}  compile {compile_s:7.2f} s  run {run_s:8.3f} s  "
              f"{case['samples_per_s']:12.4g} samples/s  rel_err {err:.2e}", flush=True)

    for impl, solver, sub in (("auvjax", "tsit5", 3), ("auvjax_rk4", "rk4", 5)):
        for C in args.contexts:
            p, e = take(all_params, C), take(all_exc, C)
            t0 = time.perf_counter()
            simulate(p, e, args.sim_seconds, 1.0, solver=solver, substeps=sub)  # compile + run
            first = time.perf_counter() - t0
            runs = []
            for _ in range(args.repeats):
                sim = None  # free the previous result first, as a user's next call would
                t0 = time.perf_counter()
                sim = simulate(p, e, args.sim_seconds, 1.0, solver=solver, substeps=sub)
                runs.append(time.perf_counter() - t0)
            run = float(np.median(runs))
            r = min(R, C)
            err = rel_err(sim.nu[:r, :args.ref_seconds], ref[:r])
            record(impl, C, args.sim_seconds, max(first - run, 0.0), run, err, runs)

    Tp = min(args.peer_seconds, args.sim_seconds)
    for C in args.contexts:
        p, e = take(all_params, C), take(all_exc, C)
        t0 = time.perf_counter()
        ys = numpy_rk4(p, e, Tp, substeps=5)
        run = time.perf_counter() - t0
        r, n = min(R, C), min(args.ref_seconds, Tp)
        record("numpy_rk4", C, Tp, 0.0, run, rel_err(ys[:r, :n, :3], ref[:r, :n]))

    Cs = min(args.scipy_contexts, C_max)
    t0 = time.perf_counter()
    ys = scipy_loop(take(all_params, Cs), take(all_exc, Cs), Tp, Cs)
    run = time.perf_counter() - t0
    n = min(args.ref_seconds, Tp)
    record("scipy_solve_ivp", Cs, Tp, 0.0, run, rel_err(ys[:, :n, :3], ref[:Cs, :n]))

    def rate(impl, C=None):
        rows = [c for c in cases if c["impl"] == impl and (C is None or c["contexts"] == C)]
        return max(c["samples_per_s"] for c in rows) if rows else float("nan")

    C_cmp = 100 if 100 in args.contexts else max(args.contexts)
    ratios = {
        "contexts": C_cmp,
        "auvjax_vs_numpy_rk4": rate("auvjax", C_cmp) / rate("numpy_rk4", C_cmp),
        "auvjax_vs_scipy_loop": rate("auvjax", C_cmp) / rate("scipy_solve_ivp"),
        "auvjax_rk4_vs_numpy_rk4": rate("auvjax_rk4", C_cmp) / rate("numpy_rk4", C_cmp),
    }
    print("ratios (samples/s, same process):", json.dumps(ratios, indent=1))
    result = {"cases": cases, "ratios": ratios,
              **made_by(),
              "date": time.strftime("%Y-%m-%d")}
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(result, indent=1))
        print(f"wrote {args.json}")


if __name__ == "__main__":
    main()
