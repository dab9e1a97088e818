"""The context table (Table I) and the excitation signals."""

import os
import re

import numpy as np
import pytest

from auvjax.contexts import apply_context, context_table, stack_contexts
from auvjax.errors import ConfigError
from auvjax.inputs import command, draw_excitation, draw_excitations

from .conftest import ROOT


def test_each_context_differs_from_nominal_exactly_as_specified(planar):
    specs = context_table(100, 3, seed=7, damage_factor=0.4, damping_factor=2.5)
    kinds = [s.kind for s in specs[:10]]
    assert kinds == ["nominal", "thruster_damaged", "damping_surge", "thruster_broken", "damping_yaw",
                     "random_damping", "random_damping", "random_damping",
                     "random_thruster", "random_thruster"]
    P = stack_contexts(planar, specs)
    D0, L0 = np.asarray(planar.D), np.asarray(planar.D_lin)
    g0 = np.asarray(planar.thrusters.gain)
    for k, s in enumerate(specs):
        scale = np.sqrt(np.asarray(s.damping_scale))
        S = scale[:, None] * scale[None, :]
        np.testing.assert_allclose(P.D[k], D0 * S[None], rtol=1e-14)
        np.testing.assert_allclose(P.D_lin[k], L0 * S, rtol=1e-14)
        np.testing.assert_allclose(P.thrusters.gain[k], g0 * np.asarray(s.thruster_gain))
        np.testing.assert_array_equal(P.M[k], planar.M)  # mass never changes
        np.testing.assert_array_equal(P.thrusters.allocation[k], planar.thrusters.allocation)
    assert specs[1].thruster_gain == (0.4, 1.0, 1.0)
    assert specs[3].thruster_gain == (0.0, 1.0, 1.0)
    assert specs[2].damping_scale == (2.5, 1.0, 1.0) and specs[4].damping_scale == (1.0, 1.0, 2.5)
    # diagonal damping entries scale exactly by the factor
    assert float(P.D[2][0, 0, 0]) == pytest.approx(2.5 * float(D0[0, 0, 0]))
    random = [s for s in specs if s.kind.startswith("random")]
    factors = np.concatenate([np.r_[s.damping_scale, s.thruster_gain] for s in random])
    changed = factors[factors != 1.0]
    assert changed.min() >= 0.5 and changed.max() <= 3.0 and len(random) == 95
    assert len({s.description for s in specs}) == 100


def test_contexts_are_deterministic_and_prefix_stable():
    a = context_table(100, 3, seed=3)
    b = context_table(10, 3, seed=3)
    assert a[:10] == b  # D10 is the first ten contexts of D100
    assert context_table(10, 3, seed=4)[5] != b[5]


def test_context_validation(planar):
    with pytest.raises(ConfigError):
        context_table(0, 3)
    with pytest.raises(ConfigError):
        context_table(10, 3, random_range=(2.0, 1.0))
    spec = context_table(9, 3)[8]
    with pytest.raises(ConfigError, match="thruster gains"):
        apply_context(planar, spec.__class__(8, "x", "x", (1, 1, 1), (1.0, 2.0)))


def test_contexts_that_would_be_one_planar_vehicle_are_refused_before_any_simulation(vehicle):
    """No gate can tell apart two contexts of one planar vehicle: thruster 1 damaged where it
    pushes nothing in the plane (a vertical thruster listed first), or a damage or damping
    factor of 1. The dataset and the missions refuse them, naming both contexts and why; the
    vehicle's other contexts (random gains of every thruster, its vertical one too) stay."""
    from auvjax.config import DataConfig
    from auvjax.generate import build_dataset, data_contexts
    from auvjax.missions import simulate_missions
    from auvjax.vehicle import planar_inert, to_planar, vehicle_from_dict, vehicle_to_dict

    for K in (3, 10, 100):
        assert len(data_contexts(DataConfig(num_contexts=K), vehicle)) == K
    d = vehicle_to_dict(vehicle)
    lift = {"name": "lift", "position": [0.3, 0.0, 0.0], "direction": [0.0, 0.0, 1.0], "k_quad": 0.02,
            "k_lin": 0.1, "command_limit": 13.0}
    first = vehicle_from_dict({**d, "thrusters": [lift, *d["thrusters"]]})
    last = vehicle_from_dict({**d, "thrusters": [*d["thrusters"], lift]})
    assert planar_inert(to_planar(first)).tolist() == [True, False, False, False]
    assert len(data_contexts(DataConfig(num_contexts=10), last)) == 10
    small = DataConfig(num_contexts=3, duration_s=100.0, series_length=10)
    cases = ((first, small, re.escape("contexts 0 (nominal) and 1 (thruster 1 damaged (gain 0.5)) are one planar "
                                      "vehicle, which no gate can tell apart: thrusters ['lift'] give no surge")),
             (vehicle, DataConfig(**{**small.__dict__, "damage_factor": 1.0}), "contexts 0 .* and 1 .*: a "
              "data.damage_factor or data.damping_factor of 1 changes nothing"),
             (vehicle, DataConfig(**{**small.__dict__, "damping_factor": 1.0}), r"contexts 0 \(nominal\) and 2 "
              r"\(surge damping x1\)"))
    for veh, data, message in cases:
        with pytest.raises(ConfigError, match=message):
            build_dataset(data, veh, progress=False)
        with pytest.raises(ConfigError, match=message):
            simulate_missions(veh, data, num_missions=1, duration_s=50.0, switch_range_s=(10.0, 40.0))


def test_excitation_is_phase_continuous_and_in_range():
    exc = draw_excitation(0, 2, 3, 5000.0, amplitude=11.0)
    assert exc.period.shape == (5, 3)
    assert exc.period.min() >= 20.0 and exc.period.max() <= 70.0
    assert len(np.unique(exc.period)) == 15  # drawn independently per segment and thruster
    t = np.arange(0.0, 5000.0, 0.05)
    n = np.stack([np.asarray(command(exc, ti)) for ti in t[::10]])
    assert np.abs(n).max() <= 11.0 + 1e-12
    # no jump at segment boundaries: left and right limits agree
    for b in (1000.0, 2000.0, 3000.0, 4000.0):
        left, right = np.asarray(command(exc, b - 1e-7)), np.asarray(command(exc, b))
        np.testing.assert_allclose(left, right, atol=1e-5)


def test_excitation_deterministic_and_independent_per_context():
    a = draw_excitations(5, 4, 3, 3000.0, amplitude=10.0)
    b = draw_excitations(5, 4, 3, 3000.0, amplitude=10.0)
    np.testing.assert_array_equal(a.period, b.period)
    assert not np.allclose(a.period[0], a.period[1])
    np.testing.assert_array_equal(draw_excitation(5, 2, 3, 3000.0, 10.0).period, a.period[2])
    with pytest.raises(ConfigError):
        draw_excitation(0, 0, 3, 100.0, 1.0, period_range_s=(0.0, 5.0))


def test_context_twins_split_errors_by_factor_distance():
    import importlib.util

    path = os.path.join(ROOT, "experiments", "context_twins.py")
    spec = importlib.util.spec_from_file_location("context_twins", path)
    twins = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(twins)
    damping = np.ones((3, 3))
    gain = np.array([[1.0, 1.0, 1.0], [1.0, 1.05, 1.0], [0.0, 1.0, 1.0]])  # context 2: a broken thruster
    d = twins.context_distance(damping, gain)
    assert np.isinf(np.diag(d)).all() and np.allclose(d, d.T)
    assert abs(d[0, 1] - np.log(1.05)) < 1e-12 and d[0, 2] > 6  # broken: far from every working one
    cm = np.array([[10, 1, 0], [2, 8, 1], [0, 0, 10]])
    split = twins.error_split(cm, d, [0.05, 0.1])
    assert split["errors"] == 4 and split["errors_within_0.05"] == 3 and split["test_windows"] == 32
    assert abs(split["test_acc"] - 28 / 32) < 1e-12 and abs(split["test_acc_twins_0.05_merged"] - 31 / 32) < 1e-12


def test_excitation_shortcut_gives_each_context_the_next_ones_commands_and_splits_labels():
    import importlib.util

    from auvjax.config import DataConfig
    from auvjax.generate import data_excitations

    path = os.path.join(ROOT, "experiments", "excitation_shortcut.py")
    spec = importlib.util.spec_from_file_location("excitation_shortcut", path)
    shortcut = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(shortcut)
    data = DataConfig(num_contexts=4, duration_s=3000.0, seed=2)
    exc, perm = shortcut.swapped_excitation(data, 3, shift=1)
    drawn = data_excitations(data, 3)
    assert perm.tolist() == [1, 2, 3, 0]
    np.testing.assert_array_equal(exc.period[0], drawn.period[1])
    np.testing.assert_array_equal(exc.phase0[3], drawn.phase0[0])
    y = np.array([0, 0, 1, 2, 3])
    shares = shortcut.label_shares(np.array([0, 1, 2, 2, 1]), y, perm)  # vehicle, commands, commands, vehicle, neither
    assert shares == {"windows": 5, "vehicle": 0.4, "commands": 0.4, "neither": 0.2}
