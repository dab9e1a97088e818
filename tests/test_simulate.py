"""Batched simulation: accuracy, convergence, batching and divergence."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from auvjax import simulate as S
from auvjax.contexts import context_table, stack_contexts
from auvjax.errors import ConfigError, SimulationDivergedError
from auvjax.inputs import command, draw_excitations


@pytest.fixture(scope="module")
def setup(planar):
    specs = context_table(10, 3, seed=0)
    params = stack_contexts(planar, specs)
    exc = draw_excitations(0, 10, 3, 1500.0, amplitude=12.0)
    ref = S.simulate(params, exc, 1500.0, 1.0, solver="dopri8", adaptive=True, rtol=1e-12, atol=1e-12)
    return params, exc, ref


def rel_err(sim, ref):
    return float(np.sqrt(((sim.nu - ref.nu) ** 2).sum() / (ref.nu**2).sum()))


def test_rk4_convergence_and_agreement_with_tsit5(setup):
    """RK4 shows order 4; Tsit5 is cheaper at equal error; both agree with tight diffrax solves.

    (At small steps every fixed-step method drops towards order 3: |ν|ν and n|n| have
    discontinuous second derivatives where a velocity or command crosses zero.)
    """
    params, exc, ref = setup
    rk4 = [rel_err(S.simulate(params, exc, 1500.0, 1.0, solver="rk4", substeps=s), ref) for s in (2, 4)]
    assert 3.5 < np.log2(rk4[0] / rk4[1]) < 4.6, rk4
    tsit5_12_evals = rel_err(S.simulate(params, exc, 1500.0, 1.0, solver="tsit5", substeps=2), ref)
    assert tsit5_12_evals < rk4[1] / 2  # 12 evaluations per sample beat RK4's 16
    # the default step is justified: far below 1e-4 relative RMS error (measured 6e-6)
    default = S.simulate(params, exc, 1500.0, 1.0)
    assert rel_err(default, ref) < 2e-5
    # and the adaptive diffrax Tsit5 agrees with the Dopri8 reference at tight tolerance
    tsit = S.simulate(params, exc, 1500.0, 1.0, solver="tsit5", adaptive=True, rtol=1e-10, atol=1e-12)
    assert rel_err(tsit, ref) < 1e-7


def test_pose_and_loop_outputs_match_the_model(setup):
    """The hot loop's heading trick keeps the pose as accurate as the velocities, and the
    ν̇, τ it emits are the model's own functions at the sampled states and commands."""
    params, exc, ref = setup
    sim = S.simulate(params, exc, 1500.0, 1.0)
    def rel(k):
        return np.sqrt(((sim.eta[..., k] - ref.eta[..., k]) ** 2).sum() / (ref.eta[..., k] ** 2).sum())

    # relative RMS errors of (x, y) and ψ, like the velocities' (< 2e-5 above); measured
    # 7.19e-5 and 1.01e-5, against 7.06e-5 and 1.01e-5 with sines at every stage
    assert rel(slice(0, 2)) < 1e-4 and rel(2) < 2e-5, (rel(slice(0, 2)), rel(2))

    assert_outputs_match_the_model(params, sim)


def assert_outputs_match_the_model(params, sim):
    """The ν̇ and τ rows the loop emits equal the model's own functions at the sampled ν and n."""
    import jax

    from auvjax.dynamics import planar_accel
    from auvjax.thrusters import thruster_tau

    def model(p, nu, cmd):
        Minv = jnp.linalg.inv(p.M)
        return jax.vmap(lambda n, c: planar_accel(Minv, p, n, c))(nu, cmd), thruster_tau(p.thrusters, cmd)

    nu_dot, tau = jax.vmap(model)(params, jnp.asarray(sim.nu), jnp.asarray(sim.cmd))
    np.testing.assert_allclose(sim.nu_dot, nu_dot, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(sim.tau, tau, rtol=1e-12, atol=1e-12)


def test_asymmetric_thrusters_simulate_like_the_model(planar):
    """The hot loop's asymmetric thrusters (forward / reverse weight columns chosen by the
    command's sign) agree with a tight diffrax solve of the model's own functions."""
    t = planar.thrusters
    p = planar.replace(thrusters=t.replace(k_quad_reverse=0.6 * t.k_quad, k_lin_reverse=0.5 * t.k_lin + 0.02))
    params = stack_contexts(p, context_table(4, 3, seed=0))
    exc = draw_excitations(1, 4, 3, 600.0, amplitude=12.0)
    ref = S.simulate(params, exc, 600.0, 1.0, solver="dopri8", adaptive=True, rtol=1e-12, atol=1e-12)
    sim = S.simulate(params, exc, 600.0, 1.0)
    assert rel_err(sim, ref) < 2e-5
    assert_outputs_match_the_model(params, sim)  # the forward / reverse weight columns
    sym = S.simulate(stack_contexts(planar, context_table(4, 3, seed=0)), exc, 600.0, 1.0)
    assert rel_err(sim, sym) > 1e-2  # the reverse curve matters


def test_vmap_equals_loop_over_contexts(setup):
    params, exc, _ = setup
    batched = S.simulate(params, exc, 300.0, 1.0)
    for c in (0, 3, 9):
        p = _index(params, c)
        e = _index(exc, c)
        single = S.simulate(p, e, 300.0, 1.0)
        np.testing.assert_allclose(batched.nu[c], single.nu[0], rtol=1e-12, atol=1e-14)
        np.testing.assert_allclose(batched.eta[c], single.eta[0], rtol=1e-12, atol=1e-12)


def _index(tree, c):
    import jax

    return jax.tree.map(lambda x: np.asarray(x)[c:c + 1], tree)


def test_outputs_are_consistent(setup):
    params, exc, _ = setup
    sim = S.simulate(params, exc, 600.0, 1.0)
    assert sim.nu.shape == (10, 600, 3) and sim.cmd.shape == (10, 600, 3)
    np.testing.assert_array_equal(sim.t, np.arange(600.0))
    # commands are the excitation at the sample times
    np.testing.assert_allclose(sim.cmd[4, 123], command(_index(exc, 4).replace(
        amplitude=exc.amplitude[4], period=exc.period[4], phase0=exc.phase0[4]), 123.0), rtol=1e-12)
    # ν̇ agrees with a central finite difference of ν sampled at 20 Hz
    fast = S.simulate(params, exc, 60.0, 20.0, substeps=1)
    fd = (fast.nu[:, 2:] - fast.nu[:, :-2]) / (2 * 0.05)
    mid = fast.nu_dot[:, 1:-1]
    assert np.sqrt(((fd - mid) ** 2).mean()) < 2e-3 * np.sqrt((mid**2).mean())
    # pose: ψ is the integral of r
    psi_trap = np.concatenate([[0.0], np.cumsum(0.5 * (sim.nu[0, 1:, 2] + sim.nu[0, :-1, 2]))])
    assert np.abs(psi_trap - sim.eta[0, :, 2]).max() < 0.05 * np.abs(sim.eta[0, :, 2]).max() + 0.05


def test_long_runs_keep_time_exact(planar):
    specs = context_table(1, 3)
    params = stack_contexts(planar, specs)
    exc = draw_excitations(0, 1, 3, 40_000.0, amplitude=5.0)
    sim = S.simulate(params, exc, 40_000.0, 1.0, solver="rk4", substeps=1, chunk_samples=20_000)
    assert sim.t[-1] == 39_999.0 and sim.t.dtype == np.float64
    # the command at the last sample equals the analytic excitation there (no phase drift)
    one = exc.replace(amplitude=exc.amplitude[0], period=exc.period[0], phase0=exc.phase0[0])
    np.testing.assert_allclose(sim.cmd[0, -1], command(one, 39_999.0), rtol=1e-9)


def test_chunking_does_not_change_results(setup):
    params, exc, _ = setup
    a = S.simulate(params, exc, 3000.0, 1.0, chunk_samples=1000)
    b = S.simulate(params, exc, 3000.0, 1.0, chunk_samples=3000)
    np.testing.assert_array_equal(a.nu, b.nu)


def test_divergence_raises_clear_error(planar):
    specs = context_table(3, 3)
    params = stack_contexts(planar, specs)
    # context 2 gets negative damping (bypassing the loader's validation) and blows up
    bad_D = np.array(params.D)
    bad_D[2] *= -50.0
    bad_lin = np.array(params.D_lin)
    bad_lin[2] *= -50.0
    params = params.replace(D=jnp.asarray(bad_D), D_lin=jnp.asarray(bad_lin))
    exc = draw_excitations(0, 3, 3, 2000.0, amplitude=12.0)
    times = []
    for chunk in (2000, 1000):  # one chunk, or two with the second in flight when the first is checked
        with pytest.raises(SimulationDivergedError) as info:
            S.simulate(params, exc, 2000.0, 1.0, chunk_samples=chunk, descriptions=[s.description for s in specs])
        err = info.value
        assert err.context == 2 and 0 < err.time_s < 2000
        assert "context 2" in str(err) and "surge damping" in str(err)
        times.append(err.time_s)
    assert times[0] == times[1]


def test_bad_arguments_are_rejected(setup):
    params, exc, _ = setup
    with pytest.raises(ConfigError, match="unknown solver"):
        S.simulate(params, exc, 10.0, solver="euler-maruyama")
    with pytest.raises(ConfigError, match="duration_s"):
        S.simulate(params, exc, -1.0)
    with pytest.raises(ConfigError, match="sample_rate_hz"):
        S.simulate(params, exc, 10.0, 0.0)
    with pytest.raises(ConfigError, match="whole number of samples"):
        S.simulate(params, exc, 10.0, 0.3333)
    # an excitation of other contexts or thrusters: was a broadcasting TypeError from inside the step
    C = params.M.shape[0]
    fewer = jax.tree.map(lambda a: a[: C - 1], exc)
    with pytest.raises(ConfigError, match=f"excitation holds {C - 1} context\\(s\\) of 3 thruster"):
        S.simulate(params, fewer, 10.0)
    with pytest.raises(ConfigError, match="of 2 thruster"):
        S.simulate(params, jax.tree.map(lambda a: a[..., :2], exc), 10.0)


def test_sharding_over_two_devices_matches_one(tmp_path):
    """Contexts sharded over 2 forced CPU devices give the single-device result."""
    import subprocess
    import sys

    from .conftest import ROOT

    script = tmp_path / "shard.py"
    script.write_text(
        "import os, sys\n"
        "os.environ['XLA_FLAGS'] = (os.environ.get('XLA_FLAGS', '')\n"
        "                           + ' --xla_force_host_platform_device_count=' + sys.argv[1])\n"
        "import numpy as np, jax\n"
        "import auvjax\n"
        "from auvjax.vehicle import load_vehicle, to_planar\n"
        "from auvjax.contexts import context_table, stack_contexts\n"
        "from auvjax.inputs import draw_excitations\n"
        "from auvjax.simulate import simulate, context_sharding\n"
        "assert jax.device_count() == int(sys.argv[1])\n"
        "assert context_sharding(4) is not None\n"
        "p = stack_contexts(to_planar(load_vehicle('dagon')), context_table(4, 3))\n"
        "sim = simulate(p, draw_excitations(0, 4, 3, 2000.0, amplitude=12.0), 2000.0, 1.0)\n"
        "np.save(sys.argv[2], sim.nu)\n")
    subprocess.run([sys.executable, str(script), "2", str(tmp_path / "nu2.npy")], cwd=ROOT, check=True, timeout=300)
    # the one-device run, in this process
    import jax

    from auvjax.simulate import context_sharding

    from auvjax.vehicle import load_vehicle, to_planar

    assert jax.device_count() == 1 and context_sharding(4) is None
    p = stack_contexts(to_planar(load_vehicle("dagon")), context_table(4, 3))
    one = S.simulate(p, draw_excitations(0, 4, 3, 2000.0, amplitude=12.0), 2000.0, 1.0)
    np.testing.assert_allclose(np.load(tmp_path / "nu2.npy"), one.nu, rtol=1e-9, atol=1e-12)
