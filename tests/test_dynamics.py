"""Invariants of the Fossen / McFarland–Whitcomb dynamics."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from hypothesis import example, given, settings
from hypothesis import strategies as st

from auvjax import dynamics as dyn
from auvjax.thrusters import thruster_force, thruster_tau
from auvjax.vehicle import rigid_body_mass_matrix, to_planar, vehicle_from_dict


def random_spd(rng, n):
    A = rng.normal(size=(n, n))
    return A @ A.T + n * np.eye(n)


def random_psd_stack(rng, n):
    B = rng.normal(size=(n, n, n))
    return np.einsum("ijk,ilk->ijl", B, B)


seeds = st.integers(0, 2**31 - 1)


@settings(max_examples=25, deadline=None)
@given(seeds, st.sampled_from([3, 6]))
def test_coriolis_is_skew_symmetric_and_does_no_work(seed, n):
    rng = np.random.default_rng(seed)
    M = jnp.asarray(random_spd(rng, n))
    nu = jnp.asarray(rng.normal(size=n))
    C = dyn.coriolis_matrix(M, nu)
    np.testing.assert_allclose(C, -C.T, atol=1e-12)
    assert abs(float(nu @ C @ nu)) < 1e-10
    np.testing.assert_allclose(dyn.coriolis_force(M, nu), C @ nu, atol=1e-12)


@settings(max_examples=25, deadline=None)
@given(seeds, st.sampled_from([3, 6]))
@example(seed=1000001, n=6)  # an element that cancels to 4e-4 from terms of order 10
def test_damping_dissipates_energy_for_psd_matrices(seed, n):
    rng = np.random.default_rng(seed)
    D = jnp.asarray(random_psd_stack(rng, n))
    D_lin = jnp.asarray(random_psd_stack(rng, n)[0])
    nu = jnp.asarray(rng.normal(size=n))
    power = float(nu @ dyn.damping_force(D, nu, D_lin))
    assert power >= -1e-12
    # and d(ν) is exactly (Σ |ν_i| D_i) ν + D_lin ν
    expected = sum(abs(float(nu[i])) * np.asarray(D[i]) for i in range(n)) @ np.asarray(nu)
    # summation order differs, so an element that cancels is only exact to the terms' scale
    scale = sum(abs(float(nu[i])) * np.abs(np.asarray(D[i])) for i in range(n)) @ np.abs(np.asarray(nu))
    np.testing.assert_allclose(dyn.damping_force(D, nu), expected, rtol=1e-12, atol=1e-12 * scale.max())


def test_mass_matrix_is_spd_and_rigid_body_form(vehicle):
    M = np.asarray(vehicle.M)
    np.testing.assert_allclose(M, M.T)
    assert np.linalg.eigvalsh(M).min() > 0
    M_RB = rigid_body_mass_matrix(10.0, np.diag([1.0, 2.0, 3.0]), np.array([0.1, 0.0, 0.2]))
    np.testing.assert_allclose(M_RB, M_RB.T)
    assert M_RB[0, 4] == pytest.approx(10.0 * 0.2)  # m z_g couples surge and pitch
    assert np.linalg.eigvalsh(M_RB).min() > 0


def test_kinematics_matrix():
    J0 = dyn.kinematics_matrix(jnp.zeros(6))
    np.testing.assert_allclose(J0, np.eye(6), atol=1e-15)
    eta = jnp.array([1.0, 2.0, 3.0, 0.3, -0.2, 1.1])
    R = np.asarray(dyn.kinematics_matrix(eta))[:3, :3]
    np.testing.assert_allclose(R @ R.T, np.eye(3), atol=1e-12)
    assert np.linalg.det(R) == pytest.approx(1.0)
    # planar kinematics is the yaw-only restriction
    nu6 = jnp.array([0.5, -0.2, 0.0, 0.0, 0.0, 0.3])
    eta6 = jnp.array([0.0, 0.0, 0.0, 0.0, 0.0, 0.7])
    full = dyn.kinematics_matrix(eta6) @ nu6
    planar = dyn.planar_kinematics(jnp.array([0.0, 0.0, 0.7]), nu6[jnp.array([0, 1, 5])])
    np.testing.assert_allclose(full[jnp.array([0, 1, 5])], planar, atol=1e-14)


def test_restoring_force():
    W, B = 100.0, 100.0
    r_g, r_b = jnp.array([0.0, 0.0, 0.05]), jnp.zeros(3)
    assert np.allclose(dyn.restoring_force(W, B, r_g, r_b, jnp.zeros(6)), 0.0)
    # rolled: the metacentric height produces a restoring (negative) roll moment
    g = dyn.restoring_force(W, B, r_g, r_b, jnp.array([0, 0, 0, 0.1, 0, 0.0]))
    assert float(g[3]) == pytest.approx(0.05 * 100.0 * np.sin(0.1))
    heavy = dyn.restoring_force(110.0, 100.0, jnp.zeros(3), jnp.zeros(3), jnp.zeros(6))
    assert float(heavy[2]) == pytest.approx(-10.0)  # τ = g(η) balance: weight excess pulls down


def symmetric_vehicle():
    """Port–starboard symmetric vehicle, planar DOFs decoupled from heave/roll/pitch in M."""
    D = np.zeros((6, 6, 6))
    for i, d in enumerate([30.0, 40.0, 60.0, 3.0, 4.0, 5.0]):
        D[i, i, i] = d
    D[0, 5, 5] = D[5, 0, 0] = 0.5  # couplings inside the plane are allowed
    D[1, 1, 5] = D[1, 5, 1] = 0.8
    D[1, 5, 5] = 0.1  # keeps D[1] positive semi-definite
    return vehicle_from_dict({
        "name": "symmetric",
        "rigid_body": {"mass": 60.0, "inertia": [3.0, 5.0, 4.0], "r_g": [0.0, 0.0, 0.0]},
        "buoyancy": {"force": 60 * 9.81, "r_b": [0.0, 0.0, -0.05]},
        "added_mass": np.diag([10.0, 30.0, 40.0, 1.0, 2.0, 2.5]).tolist(),
        "damping": {"linear": [5.0, 6.0, 7.0, 1.0, 1.0, 1.5], "quadratic": D.tolist()},
        "thrusters": [
            {"position": [0.0, -0.2, 0.0], "direction": [1, 0, 0], "k_quad": 0.05},
            {"position": [0.0, 0.2, 0.0], "direction": [1, 0, 0], "k_quad": 0.05},
            {"position": [-0.5, 0.0, 0.0], "direction": [0, 1, 0], "k_quad": 0.04, "k_lin": 0.1},
        ],
    })


def test_planar_model_equals_restricted_six_dof(rng):
    v6 = symmetric_vehicle()
    v3 = to_planar(v6)
    P = np.array([0, 1, 5])
    for _ in range(10):
        nu3 = rng.normal(size=3) * 0.5
        cmd = rng.uniform(-13, 13, size=3)
        nu6 = np.zeros(6)
        nu6[P] = nu3
        eta6 = np.zeros(6)
        eta6[5] = rng.uniform(-3, 3)
        tau6 = thruster_tau(v6.thrusters, jnp.asarray(cmd))
        acc6 = dyn.forward_dynamics(v6, jnp.asarray(eta6), jnp.asarray(nu6), tau6)
        acc3 = dyn.forward_dynamics(v3, jnp.asarray(eta6[[0, 1, 5]]), jnp.asarray(nu3),
                                    thruster_tau(v3.thrusters, jnp.asarray(cmd)))
        np.testing.assert_allclose(acc6[P], acc3, rtol=1e-12, atol=1e-14)
        # heave, roll and pitch stay at rest: the plane is invariant
        np.testing.assert_allclose(acc6[np.array([2, 3, 4])], 0.0, atol=1e-12)


def test_regressor_form_equals_forward_dynamics(planar, rng):
    p = planar.replace(M=planar.M + jnp.asarray([[0, 2.0, 1.0], [2.0, 0, 0.5], [1.0, 0.5, 0]]),
                       D=planar.D + jnp.asarray(random_psd_stack(rng, 3)))
    W = dyn.planar_feature_weights(p)
    for _ in range(10):
        nu, cmd = jnp.asarray(rng.normal(size=3)), jnp.asarray(rng.uniform(-13, 13, 3))
        ref = dyn.forward_dynamics(p, jnp.zeros(3), nu, thruster_tau(p.thrusters, cmd))
        np.testing.assert_allclose(dyn.planar_accel_features(W, nu, cmd), ref, rtol=1e-11, atol=1e-14)


def test_steady_state_pure_surge_matches_analytic(planar):
    """Equal commands on the two surge thrusters: X = d_lin u + d_quad u|u| at steady state."""
    n = 8.0
    cmd = jnp.array([n, n, 0.0])
    X = float(thruster_tau(planar.thrusters, cmd)[0])
    d_lin, d_quad = float(planar.D_lin[0, 0]), float(planar.D[0, 0, 0])
    u_star = (-d_lin + np.sqrt(d_lin**2 + 4 * d_quad * X)) / (2 * d_quad)

    f = jax.jit(lambda nu: dyn.forward_dynamics(planar, jnp.zeros(3), nu, thruster_tau(planar.thrusters, cmd)))
    nu, h = jnp.zeros(3), 0.1
    for _ in range(3000):  # 300 s of RK4, many surge time constants
        k1 = f(nu); k2 = f(nu + h / 2 * k1); k3 = f(nu + h / 2 * k2); k4 = f(nu + h * k3)  # noqa: E702
        nu = nu + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    assert float(nu[0]) == pytest.approx(u_star, rel=1e-9)
    assert abs(float(nu[1])) < 1e-12 and abs(float(nu[2])) < 1e-12  # symmetric: no sway, no yaw


def test_thruster_model(planar):
    t = planar.thrusters
    cmd = jnp.array([2.0, -3.0, 0.0])
    np.testing.assert_allclose(thruster_force(t, cmd), 0.05 * np.array([4.0, -9.0, 0.0]))
    broken = t.replace(gain=jnp.array([0.0, 1.0, 1.0]))
    assert float(thruster_force(broken, cmd)[0]) == 0.0


def asymmetric(thrusters, reverse_factor=0.6):
    """The same thrusters giving ``reverse_factor`` of their thrust (and a changed slope) backwards."""
    return thrusters.replace(k_quad_reverse=thrusters.k_quad * reverse_factor,
                             k_lin_reverse=thrusters.k_lin * 0.5 + 0.02)


def test_asymmetric_thruster_model(planar):
    t = asymmetric(planar.thrusters)
    assert t.asymmetric and not planar.thrusters.asymmetric
    cmd = jnp.array([2.0, -3.0, -1.0])
    kq, kl = np.asarray(t.k_quad), np.asarray(t.k_lin)
    expected = [kq[0] * 4.0 + kl[0] * 2.0,  # forward: the forward curve
                -0.6 * kq[1] * 9.0 - (0.5 * kl[1] + 0.02) * 3.0,  # backward: the reverse curve
                -0.6 * kq[2] * 1.0 - (0.5 * kl[2] + 0.02) * 1.0]
    np.testing.assert_allclose(thruster_force(t, cmd), expected, rtol=1e-12)
    # reverse coefficients equal to the forward ones give the symmetric model
    same = planar.thrusters.replace(k_quad_reverse=planar.thrusters.k_quad, k_lin_reverse=planar.thrusters.k_lin)
    np.testing.assert_allclose(thruster_force(same, cmd), thruster_force(planar.thrusters, cmd), rtol=1e-12)


def test_regressor_form_with_asymmetric_thrusters(planar, rng):
    p = planar.replace(thrusters=asymmetric(planar.thrusters))
    W = dyn.planar_feature_weights(p)
    assert W.shape == (3, 4 * 3 + 18) and dyn.is_asymmetric(W, 3)
    for _ in range(10):  # commands of both signs, zero included
        nu, cmd = jnp.asarray(rng.normal(size=3)), jnp.asarray(rng.choice([-1.0, 0.0, 1.0], 3) * rng.uniform(0, 13, 3))
        ref = dyn.forward_dynamics(p, jnp.zeros(3), nu, thruster_tau(p.thrusters, cmd))
        np.testing.assert_allclose(dyn.planar_accel_features(W, nu, cmd), ref, rtol=1e-11, atol=1e-14)
    with pytest.raises(ValueError, match="features"):
        dyn.is_asymmetric(W[:, :-1], 3)


def test_asymmetric_thrusters_round_trip_through_yaml(tmp_path):
    from auvjax.vehicle import load_vehicle, save_vehicle

    v = symmetric_vehicle()
    v = v.replace(thrusters=asymmetric(v.thrusters))
    back = load_vehicle(save_vehicle(v, tmp_path / "asym.yaml"))
    assert back.thrusters.asymmetric
    for name in ("k_quad", "k_lin", "k_quad_reverse", "k_lin_reverse"):
        np.testing.assert_allclose(getattr(back.thrusters, name), getattr(v.thrusters, name), rtol=1e-12)
    assert not load_vehicle(save_vehicle(symmetric_vehicle(), tmp_path / "sym.yaml")).thrusters.asymmetric


def test_dynamics_work_under_jit_vmap_and_grad(vehicle):
    nu = jnp.array([0.3, 0.1, 0.0, 0.0, 0.0, 0.2])
    eta = jnp.zeros(6)
    tau = jnp.array([5.0, 1.0, 0.0, 0.0, 0.0, 0.5])
    f = jax.jit(dyn.forward_dynamics)
    batched = jax.vmap(f, in_axes=(None, None, 0, None))(vehicle, eta, jnp.stack([nu, 2 * nu]), tau)
    np.testing.assert_allclose(batched[0], f(vehicle, eta, nu, tau))
    # gradient of the surge acceleration w.r.t. the surge quadratic damping: -u|u|/M_uu-ish, finite
    g = jax.grad(lambda v: dyn.forward_dynamics(v, eta, nu, tau)[0])(vehicle)
    assert float(g.D[0, 0, 0]) < 0 and np.isfinite(np.asarray(g.M)).all()
