"""Tests of the attractor model, paper eq. 5 (``lfd.attractor``)."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from lfd.attractor import (
    KD_DEFAULT,
    KP_DEFAULT,
    attractor,
    attractor_euclidean,
    control_input,
    default_gains,
    simulate_virtual_system,
    virtual_acceleration,
)
from lfd.manifolds import R3S3, Euclidean, quat_exp, quat_from_xyzw, quat_mul, quat_to_xyzw


def random_poses(rng, n):
    q = rng.normal(size=(n, 4))
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    return np.concatenate([rng.normal(size=(n, 3)), q], axis=1)


def random_spd(rng, n, lo, hi):
    A = rng.normal(size=(n, n))
    Q, _ = np.linalg.qr(A)
    return Q @ np.diag(rng.uniform(lo, hi, n)) @ Q.T


def same_pose(a, b, atol=1e-12):
    """Poses equal up to the sign of the quaternion."""
    a, b = np.atleast_2d(a), np.atleast_2d(b)
    sign = np.sign(np.sum(a[:, 3:] * b[:, 3:], axis=1, keepdims=True))
    return np.allclose(a[:, :3], b[:, :3], atol=atol) and np.allclose(
        a[:, 3:], sign * b[:, 3:], atol=atol
    )


@pytest.fixture
def rng():
    return np.random.default_rng(1234)


# --- gains and units --------------------------------------------------------------------------
def test_default_gains_are_the_papers_and_critically_damped():
    K_p, K_d = default_gains()
    assert np.array_equal(K_p, 400.0 * np.eye(6)) and np.array_equal(K_d, 40.0 * np.eye(6))
    assert KP_DEFAULT == 400.0 and KD_DEFAULT == 40.0
    # critical damping of the unit-mass / unit-inertia virtual system: K_d = 2 sqrt(K_p)
    assert np.allclose(K_d, 2.0 * np.sqrt(K_p))
    assert default_gains(Euclidean(2))[0].shape == (2, 2)


def test_control_input_is_the_bracket_of_eq5(rng):
    xd, xdd, f = rng.normal(size=(3, 10, 6))
    K_d = random_spd(rng, 6, 1, 50)
    assert np.allclose(control_input(xd, xdd, f, K_d), xd @ K_d.T + xdd - f)
    assert np.allclose(control_input(xd, xdd, f), 40.0 * xd + xdd - f)
    assert control_input(xd[0], xdd[0], f[0]).shape == (6,)


# --- closed forms ------------------------------------------------------------------------------
def test_force_only_static_contact(rng):
    """x = y would hold without force; with a wrench f at rest the attractor is y = x - K^-1 f."""
    x = random_poses(rng, 5)
    f = rng.normal(size=(5, 6)) * [10, 10, 10, 1, 1, 1]
    K_p = random_spd(rng, 6, 100, 1000)
    K_p[:3, 3:] = K_p[3:, :3] = 0.0
    zero = np.zeros((5, 6))
    y = attractor(x, zero, zero, f, K_p)
    d = -np.linalg.solve(K_p, f.T).T
    assert np.allclose(y[:, :3], x[:, :3] + d[:, :3], atol=1e-14)
    assert same_pose(y, R3S3.exp(x, d))
    # and the virtual system is then in equilibrium: zero acceleration
    assert np.allclose(virtual_acceleration(x, zero, y, f, K_p), 0.0, atol=1e-10)


def test_pushing_down_puts_the_attractor_below_the_surface():
    x = np.array([0.4, 0.0, 0.1, 1.0, 0.0, 0.0, 0.0])
    f = np.array([0.0, 0.0, 20.0, 0.0, 0.0, 0.0])  # the table pushes the tool up
    y = attractor(x, np.zeros(6), np.zeros(6), f)
    assert y[2] == pytest.approx(0.1 - 20.0 / 400.0)
    assert np.allclose(y[3:], x[3:])


def test_velocity_only(rng):
    x = random_poses(rng, 4)
    xd = rng.normal(size=(4, 6)) * 0.1
    zero = np.zeros((4, 6))
    y = attractor(x, xd, zero, zero)
    # default gains: Log_x(y) = K_p^-1 K_d xd = xd / 10
    assert np.allclose(R3S3.log(x, y), xd / 10.0, atol=1e-13)
    assert np.allclose(y[:, :3], x[:, :3] + xd[:, :3] / 10.0)


def test_rotation_only_matches_rotation_vector_formula(rng):
    """Orientation part: q_y = exp(K_rot^-1 u_rot) * q_x (world-frame rotation vector), checked
    against SciPy's independent rotation-vector implementation."""
    n = 6
    x = random_poses(rng, n)
    xd, xdd, f = (np.zeros((n, 6)) for _ in range(3))
    xd[:, 3:] = rng.normal(size=(n, 3))
    xdd[:, 3:] = rng.normal(size=(n, 3)) * 5
    f[:, 3:] = rng.normal(size=(n, 3)) * 2
    K_rot = random_spd(rng, 3, 20, 300)
    D_rot = random_spd(rng, 3, 5, 40)
    K_p = np.eye(6) * 400.0
    K_p[3:, 3:] = K_rot
    K_d = np.eye(6) * 40.0
    K_d[3:, 3:] = D_rot
    y = attractor(x, xd, xdd, f, K_p, K_d)
    w = np.linalg.solve(K_rot, (xd[:, 3:] @ D_rot.T + xdd[:, 3:] - f[:, 3:]).T).T
    expect = Rotation.from_rotvec(w) * Rotation.from_quat(quat_to_xyzw(x[:, 3:]))
    qy = quat_from_xyzw(expect.as_quat())
    assert np.allclose(y[:, :3], x[:, :3])  # no translation
    assert same_pose(np.c_[y[:, :3], y[:, 3:]], np.c_[x[:, :3], qy], atol=1e-12)
    assert np.allclose(np.linalg.norm(y[:, 3:], axis=1), 1.0)


def test_exp_log_consistency_and_inverse(rng):
    T = 50
    x = random_poses(rng, T)
    xd, xdd = rng.normal(size=(2, T, 6))
    f = rng.normal(size=(T, 6)) * 10
    K_p = random_spd(rng, 6, 100, 2000)
    K_d = random_spd(rng, 6, 10, 60)
    y = attractor(x, xd, xdd, f, K_p, K_d)
    u = control_input(xd, xdd, f, K_d)
    assert np.allclose(R3S3.log(x, y), np.linalg.solve(K_p, u.T).T, atol=1e-12)
    # eq. 5 inverts the virtual dynamics
    assert np.allclose(virtual_acceleration(x, xd, y, f, K_p, K_d), xdd, atol=1e-9)
    y2 = random_poses(rng, T)
    y2[:, :3] = x[:, :3] + rng.normal(size=(T, 3)) * 0.05
    y2[:, 3:] = quat_mul(quat_exp(rng.normal(size=(T, 3)) * 0.5), x[:, 3:])
    a = virtual_acceleration(x, xd, y2, f, K_p, K_d)
    assert same_pose(attractor(x, xd, a, f, K_p, K_d), y2, atol=1e-12)


def test_per_step_gains_equal_stepwise_constant_gains(rng):
    T = 7
    x = random_poses(rng, T)
    xd, xdd, f = rng.normal(size=(3, T, 6))
    K_p = np.stack([random_spd(rng, 6, 50, 500) for _ in range(T)])
    K_d = np.stack([random_spd(rng, 6, 5, 50) for _ in range(T)])
    y = attractor(x, xd, xdd, f, K_p, K_d)
    for t in range(T):
        assert same_pose(y[t], attractor(x[t], xd[t], xdd[t], f[t], K_p[t], K_d[t]))


def test_euclidean_variant_is_eq5_verbatim(rng):
    T, n = 9, 3
    x, xd, xdd, f = rng.normal(size=(4, T, n))
    K_p = random_spd(rng, n, 10, 100)
    K_d = random_spd(rng, n, 1, 10)
    expect = x + np.linalg.solve(K_p, (xd @ K_d.T + xdd - f).T).T
    assert np.allclose(attractor_euclidean(x, xd, xdd, f, K_p, K_d), expect)
    assert np.allclose(attractor(x, xd, xdd, f, K_p, K_d, manifold=Euclidean(n)), expect)
    # defaults
    assert np.allclose(attractor_euclidean(x, xd, xdd, f), x + (40 * xd + xdd - f) / 400)


def test_single_sample_shapes(rng):
    x = random_poses(rng, 1)[0]
    y = attractor(x, np.ones(6), np.zeros(6), np.zeros(6))
    assert y.shape == (7,)
    assert virtual_acceleration(x, np.zeros(6), y, np.zeros(6)).shape == (6,)


@settings(max_examples=40, deadline=None)
@given(
    seed=st.integers(0, 2**32 - 1),
    scale=st.floats(0.01, 1.0),
)
def test_property_log_of_attractor_is_compliance_times_input(seed, scale):
    rng = np.random.default_rng(seed)
    T = 5
    x = random_poses(rng, T)
    xd, xdd, f = rng.normal(size=(3, T, 6)) * scale
    K_p = random_spd(rng, 6, 5, 3000)
    y = attractor(x, xd, xdd, f, K_p)
    v = np.linalg.solve(K_p, control_input(xd, xdd, f).T).T
    # Log o Exp = id inside the injectivity radius (|rotation| < pi)
    inside = np.linalg.norm(v[:, 3:], axis=1) < np.pi - 1e-6
    assert np.allclose(R3S3.log(x, y)[inside], v[inside], atol=1e-9)


# --- the virtual system --------------------------------------------------------------------------
def test_simulated_data_obey_eq5_exactly(rng):
    T = 300
    x0 = random_poses(rng, 2)
    y = np.repeat(random_poses(rng, 1), T, axis=0)
    y[:, :3] = x0[0, :3] + 0.05
    f = rng.normal(size=(2, T, 6)) * [5, 5, 5, 0.5, 0.5, 0.5]
    K_p = np.diag([300, 800, 1500, 30, 60, 120.0])
    x, xd, xdd = simulate_virtual_system(x0, y, f, K_p, dt=1e-3)
    assert x.shape == (2, T, 7) and xd.shape == xdd.shape == (2, T, 6)
    for b in range(2):
        assert same_pose(attractor(x[b], xd[b], xdd[b], f[b], K_p), y, atol=1e-9)


def test_simulation_settles_at_the_static_contact_pose(rng):
    """Under a constant wrench the virtual system comes to rest where K Log_x(y) + f = 0, i.e.
    at the pose whose eq.-5 attractor is y."""
    T = 4000
    y = np.repeat(random_poses(rng, 1), T, axis=0)
    f = np.tile([5.0, -3.0, 8.0, 0.3, -0.2, 0.1], (T, 1))
    x, xd, xdd = simulate_virtual_system(y[0], y, f, dt=1e-3, substeps=2)
    assert np.abs(xd[-1]).max() < 1e-6
    assert np.allclose(R3S3.log(x[-1], y[-1]), -f[-1] / 400.0, atol=1e-8)


# --- validation --------------------------------------------------------------------------------
@pytest.fixture
def good(rng):
    T = 4
    return random_poses(rng, T), *rng.normal(size=(3, T, 6))


def test_rejects_bad_shapes(good):
    x, xd, xdd, f = good
    with pytest.raises(ValueError, match="xd"):
        attractor(x, xd[:3], xdd, f)
    with pytest.raises(ValueError, match="x"):
        attractor(x[:, :6], xd, xdd, f)
    with pytest.raises(ValueError, match="K_p"):
        attractor(x, xd, xdd, f, np.eye(5))
    with pytest.raises(ValueError, match="K_p"):
        attractor(x, xd, xdd, f, np.stack([np.eye(6)] * 3))  # T = 4 steps


def test_rejects_nan(good):
    x, xd, xdd, f = good
    f = f.copy()
    f[2, 4] = np.nan
    with pytest.raises(ValueError, match="f.*NaN"):
        attractor(x, xd, xdd, f)
    x = x.copy()
    x[1, 0] = np.nan
    with pytest.raises(ValueError, match="NaN"):
        attractor(x, xd, xdd, np.zeros_like(xd))
    K = np.eye(6)
    K[0, 0] = np.nan
    with pytest.raises(ValueError, match="K_p.*NaN"):
        attractor(good[0], xd, xdd, np.zeros_like(xd), K)


def test_rejects_non_unit_quaternion(good):
    x, xd, xdd, f = good
    x = x.copy()
    x[3, 3:] *= 1.01
    with pytest.raises(ValueError, match="unit quaternion"):
        attractor(x, xd, xdd, f)


def test_rejects_non_spd_stiffness_and_bad_damping(good):
    x, xd, xdd, f = good
    K = np.diag([400, 400, 400, 400, 400, -1.0])
    with pytest.raises(ValueError, match="K_p.*positive definite"):
        attractor(x, xd, xdd, f, K)
    with pytest.raises(ValueError, match="K_p.*positive definite"):
        attractor(x, xd, xdd, f, np.diag([400.0] * 5 + [0.0]))
    A = 400 * np.eye(6)
    A[0, 1] = 10.0
    with pytest.raises(ValueError, match="K_p.*symmetric"):
        attractor(x, xd, xdd, f, A)
    Ks = np.stack([400 * np.eye(6)] * 4)
    Ks[2, 5, 5] = -3.0
    with pytest.raises(ValueError, match="K_p at step 2"):
        attractor(x, xd, xdd, f, Ks)
    with pytest.raises(ValueError, match="K_d.*semi-definite"):
        attractor(x, xd, xdd, f, None, -np.eye(6))
    # zero damping is allowed (PSD)
    attractor(x, xd, xdd, f, None, np.zeros((6, 6)))
