"""Tests of lfd.lqt: the Riccati LQT against the batch least-squares solution, and the pose LQT
on R^3 x S^3 against the Euclidean LQT where the two must agree (fixed-axis rotations of any total
angle, translations), plus conventions, invariances and input validation."""

from __future__ import annotations

import warnings

import numpy as np
import pytest
from hypothesis import HealthCheck, example, given, settings
from hypothesis import strategies as st
from scipy.linalg import expm

from lfd.lqt import (
    LQTConvergenceWarning,
    LQTGains,
    _kernels,
    _pose_exp,
    _pose_log,
    _riccati_any,
    _track_any,
    default_r,
    integrator_chain,
    lqt,
    lqt_gains,
    lqt_pose,
)
from lfd.manifolds import R3S3, quat_exp, quat_mul
from lfd.reference import lqt_batch

# ---------------------------------------------------------------------------------------------
# The oracle: the whole trajectory as one least-squares problem (lfd.reference.lqt_batch)
# ---------------------------------------------------------------------------------------------
batch_lqt = lqt_batch


def rel_err(a, b):
    scale = max(np.abs(b).max(initial=0.0), 1e-12)
    return np.abs(a - b).max(initial=0.0) / scale


def random_psd(rng, T, D, scale, pattern):
    """Precisions: full, block/diagonal (decoupled axes), singular, or zero at some steps."""
    G = rng.normal(size=(T, D, D))
    Q = G @ np.swapaxes(G, 1, 2) * scale / D
    if pattern == "diagonal":
        Q = Q * np.eye(D)
    elif pattern == "block" and D >= 2:
        Q[:, 0, 1:] = 0.0
        Q[:, 1:, 0] = 0.0
    elif pattern == "singular":
        v = rng.normal(size=(T, D, 1))
        Q = v @ np.swapaxes(v, 1, 2) * scale
    if pattern != "full":
        Q[rng.random(T) < 0.2] = 0.0  # steps without tracking (precision 0)
    Q[-1] += np.eye(D) * scale * 1e-3  # keep the problem well posed at the end
    return Q


@st.composite
def lqt_problems(draw):
    order = draw(st.sampled_from([2, 3]))
    D = draw(st.integers(1, 3))
    T = draw(st.integers(1, 50))
    pattern = draw(st.sampled_from(["full", "diagonal", "block", "singular"]))
    with_vel = draw(st.booleans())
    seed = draw(st.integers(0, 2**32 - 1))
    return order, D, T, pattern, with_vel, seed


@settings(max_examples=120, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(lqt_problems())
@example((3, 3, 2, "diagonal", False, 3))  # a jerk of 5e-5 at dt = 1.5 ms: round-off / dt
def test_matches_batch_least_squares(problem):
    order, D, T, pattern, with_vel, seed = problem
    rng = np.random.default_rng(seed)
    dt = 10 ** rng.uniform(-3, -1)
    q = 10 ** rng.uniform(0, 4)
    bandwidth = 10 ** rng.uniform(np.log10(2.0), np.log10(30.0))
    r = q / bandwidth ** (2 * order)
    mu = rng.normal(size=(T, D))
    Qp = random_psd(rng, T, D, q, pattern)
    Qv = random_psd(rng, T, D, q * 1e-2, "diagonal") if with_vel else None
    x0 = rng.normal(size=(order, D))
    res = lqt(
        mu,
        Qp,
        dt,
        order=order,
        r=r,
        x0=x0[0],
        v0=x0[1],
        a0=x0[2] if order == 3 else None,
        vel_prec=Qv,
    )
    X, U = batch_lqt(mu, Qp, dt, order, r, x0.ravel(), Qv)
    assert rel_err(res.pos, X[:, 0]) < 1e-8
    assert rel_err(res.vel, X[:, 1]) < 1e-8
    acc = U if order == 2 else X[:, 2]
    assert rel_err(res.acc, acc) < 1e-8
    # a control that is tiny next to the states (here 4e-10 beside O(1) positions) is known
    # only to round-off of the states' scale, which the control, one derivative higher than the
    # last state, sees divided by dt: compare on that scale
    floor = 1e-6 * np.abs(X).max(initial=0.0) / dt
    assert np.abs(res.control - U).max(initial=0.0) < 1e-8 * max(np.abs(U).max(initial=0.0), floor)


@pytest.mark.parametrize("order", [2, 3])
def test_specialised_d6_kernels_match_batch_and_generic(order):
    """The D = 6 kernels (the pose problem) against the oracle and the generic kernel."""
    rng = np.random.default_rng(order)
    T, D, dt, r = 25, 6, 0.02, default_r(order)
    mu = rng.normal(size=(T, D))
    Qp = random_psd(rng, T, D, 1e3, "full")
    x0 = rng.normal(size=(order, D)) * 0.1
    res = lqt(mu, Qp, dt, order=order, x0=x0[0], v0=x0[1], a0=x0[2] if order == 3 else None)
    X, U = batch_lqt(mu, Qp, dt, order, r, x0.ravel())
    assert rel_err(res.pos, X[:, 0]) < 1e-8 and rel_err(res.control, U) < 1e-8
    A1, B1 = integrator_chain(order, dt)
    Qv = np.zeros_like(Qp)
    ric, trk = _kernels(order, D)
    assert ric is not _riccati_any
    K1, S1, _ = ric(Qp, Qv, A1, B1, r)
    K2, S2, _ = _riccati_any(Qp, Qv, A1, B1, r)
    np.testing.assert_allclose(K1, K2, rtol=1e-10, atol=1e-12 * np.abs(K2).max())
    np.testing.assert_allclose(S1, S2, rtol=1e-10, atol=1e-12 * np.abs(S2).max())
    Xa, Ua = trk(K1, S1, Qp, mu, A1, B1, x0.ravel())
    Xb, Ub = _track_any(K1, S1, Qp, mu, A1, B1, x0.ravel())
    np.testing.assert_allclose(Xa, Xb, rtol=1e-12, atol=1e-12)


# ---------------------------------------------------------------------------------------------
# Model and documented choices
# ---------------------------------------------------------------------------------------------
@pytest.mark.parametrize("order", [2, 3])
def test_integrator_chain_is_exact_discretisation(order):
    dt = 0.037
    A1, B1 = integrator_chain(order, dt)
    # continuous chain: d/dt [y, y', ..] = F [..] + G u, exact ZOH via the augmented exponential
    n = order
    M = np.zeros((n + 1, n + 1))
    M[np.arange(n), np.arange(1, n + 1)] = 1.0
    E = expm(M * dt)
    np.testing.assert_allclose(A1, E[:n, :n], rtol=1e-13, atol=1e-15)
    np.testing.assert_allclose(B1, E[:n, n], rtol=1e-13, atol=1e-15)


@pytest.mark.parametrize("order", [2, 3])
def test_outputs_obey_the_discrete_dynamics(order):
    rng = np.random.default_rng(11)
    T, D, dt = 40, 2, 0.01
    mu = np.cumsum(rng.normal(size=(T, D)), axis=0) * 0.01
    res = lqt(mu, random_psd(rng, T, D, 1e4, "full"), dt, order=order, v0=rng.normal(size=D))
    A1, B1 = integrator_chain(order, dt)
    X = np.stack([res.pos, res.vel] + ([res.acc] if order == 3 else []), axis=1)
    pred = np.einsum("ij,tjd->tid", A1, X[:-1]) + B1[None, :, None] * res.control[:-1, None]
    np.testing.assert_allclose(X[1:], pred, rtol=1e-12, atol=1e-12)
    if order == 2:
        np.testing.assert_array_equal(res.acc, res.control)
    assert np.all(res.control[-1] == 0.0)


def test_defaults_start_at_first_mean_at_rest():
    rng = np.random.default_rng(2)
    T, D = 30, 3
    mu = rng.normal(size=(T, D))
    Q = random_psd(rng, T, D, 1e4, "full")
    res = lqt(mu, Q, 0.01)
    np.testing.assert_array_equal(res.pos[0], mu[0])
    np.testing.assert_array_equal(res.vel[0], 0.0)
    same = lqt(mu, Q, 0.01, r=default_r(2), x0=mu[0], v0=np.zeros(D))
    np.testing.assert_array_equal(res.pos, same.pos)
    assert default_r(2) == pytest.approx(1e-2) and default_r(3) == pytest.approx(1e-5)


@pytest.mark.parametrize("order", [2, 3])
def test_default_r_gives_documented_bandwidth_and_is_dt_invariant(order):
    """A step of the target, Q = 1e4: rise time ~ 1/31.6 s whatever dt; trajectories agree."""
    Tf = 1.0
    out = []
    for dt in (0.01, 0.001):
        T = int(round(Tf / dt))
        mu = np.ones((T, 1))
        Q = np.full((T, 1, 1), 1e4)
        res = lqt(mu, Q, dt, order=order, x0=np.zeros(1))
        times = np.arange(T) * dt
        out.append(np.interp(np.linspace(0, Tf - 0.01, 50), times, res.pos[:, 0]))
        t_half = times[np.argmax(res.pos[:, 0] >= 0.5)]
        assert 0.3 / 31.6 < t_half < 5.0 / 31.6
    assert np.abs(out[0] - out[1]).max() < 0.03  # same trade-off at 100 Hz and 1 kHz


@pytest.mark.parametrize("order", [2, 3])
def test_diagonal_and_block_diagonal_precisions(order):
    """Diagonal precisions use the per-axis kernel; block-diagonal ones stay exactly decoupled."""
    rng = np.random.default_rng(4)
    T, D, dt = 30, 6, 0.01
    mu = rng.normal(size=(T, D))
    x0 = np.concatenate([mu[0], rng.normal(size=D)] + ([np.zeros(D)] if order == 3 else []))
    Qd = random_psd(rng, T, D, 1e3, "full") * np.eye(D)
    g = lqt_gains(Qd, dt, order=order)
    assert g.diagonal
    res = g.track(mu, v0=x0[D : 2 * D])
    X, U = batch_lqt(mu, Qd, dt, order, default_r(order), x0)
    assert rel_err(res.pos, X[:, 0]) < 1e-9 and rel_err(res.control, U) < 1e-9
    # the same numbers from the coupled kernel
    A1, B1 = integrator_chain(order, dt)
    K2, S2, _ = _kernels(order, D)[0](Qd, np.zeros_like(Qd), A1, B1, default_r(order))
    np.testing.assert_allclose(g.K, K2, rtol=1e-10, atol=1e-12 * np.abs(K2).max())
    np.testing.assert_allclose(g.Sinv, S2, rtol=1e-10, atol=1e-12 * np.abs(S2).max())
    Qb = random_psd(rng, T, D, 1e3, "full")
    Qb[:, :3, 3:] = 0.0
    Qb[:, 3:, :3] = 0.0
    gb = lqt_gains(Qb, dt, order=order)
    assert not gb.diagonal
    assert np.all(gb.K[:, :3, 3:6] == 0.0) and np.all(gb.K[:, 3:, :3] == 0.0)
    a = gb.track(mu)
    b = lqt(mu[:, :3], Qb[:, :3, :3], dt, order=order)
    np.testing.assert_allclose(a.pos[:, :3], b.pos, rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize("order", [2, 3])
def test_gains_tail_is_the_later_problem(order):
    rng = np.random.default_rng(9)
    T, D, k = 40, 3, 13
    mu = rng.normal(size=(T, D))
    Q = random_psd(rng, T, D, 1e3, "full")
    g = lqt_gains(Q, 0.01, order=order)
    x0, v0 = rng.normal(size=D), rng.normal(size=D)
    a = g.tail(k).track(mu[k:], x0=x0, v0=v0)
    b = lqt(mu[k:], Q[k:], 0.01, order=order, x0=x0, v0=v0)
    np.testing.assert_allclose(a.pos, b.pos, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(a.acc, b.acc, rtol=1e-12, atol=1e-10)
    with pytest.raises(ValueError, match="start must be in"):
        g.tail(T)


def test_single_step_horizon():
    res = lqt(np.array([[1.0, 2.0]]), np.eye(2)[None], 0.01, x0=np.zeros(2))
    np.testing.assert_array_equal(res.pos, [[0.0, 0.0]])
    np.testing.assert_array_equal(res.control, [[0.0, 0.0]])


# ---------------------------------------------------------------------------------------------
# Validation
# ---------------------------------------------------------------------------------------------
def _ok():
    T, D = 5, 2
    prec = np.broadcast_to(np.eye(D), (T, D, D)).copy()
    return dict(mu=np.zeros((T, D)), precisions=prec, dt=0.01)


@pytest.mark.parametrize(
    "change, match",
    [
        (dict(dt=0.0), "dt must be positive"),
        (dict(dt=-1.0), "dt must be positive"),
        (dict(dt=np.nan), "dt must be positive"),
        (dict(dt="a"), "dt must be a positive number"),
        (dict(order=1), "order must be one of"),
        (dict(order=True), "order must be one of"),
        (dict(r=0.0), "r .control weight. must be positive"),
        (dict(r=np.inf), "r .control weight. must be positive"),
        (dict(mu=np.zeros(5)), r"mu: expected shape \(T, D\)"),
        (dict(mu=np.full((5, 2), np.nan)), "mu: NaN or infinite"),
        (dict(precisions=np.zeros((5, 2, 3))), r"precisions: expected shape \(5, 2, 2\)"),
        (dict(precisions=np.zeros((4, 2, 2))), r"precisions: expected shape \(5, 2, 2\)"),
        (
            dict(precisions=np.array([[[1.0, 0.5], [0.0, 1.0]]] * 5)),
            r"precisions\[0\] is not symmetric",
        ),
        (
            dict(precisions=np.array([[[1.0, 0.0], [0.0, -1.0]]] * 5)),
            r"precisions\[0\] is not positive semi-definite \(smallest eigenvalue -1",
        ),
        (dict(precisions=np.array([[[1.0, 2.0], [2.0, 1.0]]] * 5)), "not positive semi-definite"),
        (
            dict(precisions=np.array([[[1.0, 0.0], [0.0, np.nan]]] * 5)),
            r"precisions\[0\] has a NaN",
        ),
        (dict(x0=np.zeros(3)), r"x0: expected shape \(2,\)"),
        (dict(v0=np.array([0.0, np.inf])), "v0: NaN or infinite"),
        (dict(a0=np.zeros(2)), "a0 .initial acceleration. is a state only for order=3"),
        (dict(vel_prec=-np.broadcast_to(np.eye(2), (5, 2, 2))), r"vel_prec\[0\] is not positive"),
    ],
)
def test_validation(change, match):
    kw = _ok()
    kw.update(change)
    with pytest.raises(ValueError, match=match):
        lqt(**kw)


def test_validation_reports_the_offending_step():
    kw = _ok()
    kw["precisions"][3] = np.diag([1.0, -0.5])
    with pytest.raises(ValueError, match=r"precisions\[3\]"):
        lqt(**kw)
    kw = _ok()
    kw["precisions"][4, 0, 0] = np.nan
    with pytest.raises(ValueError, match=r"precisions\[4\] has a NaN"):
        lqt(**kw)


def test_does_not_modify_inputs():
    rng = np.random.default_rng(0)
    mu = rng.normal(size=(10, 2))
    Q = random_psd(rng, 10, 2, 10.0, "full")
    mu0, Q0 = mu.copy(), Q.copy()
    lqt(mu, Q, 0.01)
    np.testing.assert_array_equal(mu, mu0)
    np.testing.assert_array_equal(Q, Q0)


# ---------------------------------------------------------------------------------------------
# Pose LQT on R^3 x S^3
# ---------------------------------------------------------------------------------------------
def unit(v):
    v = np.asarray(v, float)
    return v / np.linalg.norm(v)


def rot_prec_with_axis(rng, axis, lam=400.0):
    """A 6x6 precision whose rotational block has ``axis`` as an eigenvector, no lin/rot
    coupling: then the optimum never leaves the rotation about ``axis``."""
    Pl = random_psd(rng, 1, 3, 1e4, "full")[0] + np.eye(3) * 100
    e1 = unit(axis)
    e2 = unit(np.cross(e1, [1.0, 0.3, 0.1]))
    e3 = np.cross(e1, e2)
    E = np.stack([e1, e2, e3], axis=1)
    Pr = E @ np.diag([lam, 50.0, 900.0]) @ E.T
    P = np.zeros((6, 6))
    P[:3, :3] = Pl
    P[3:, 3:] = Pr
    return P, lam


def twist_targets(T, axis, total, q0, rng, n_seg=6):
    """Piecewise-constant orientations about a fixed axis turning by ``total`` (like s*)."""
    seg = np.minimum(np.arange(T) * n_seg // T, n_seg - 1)
    angles = np.linspace(0.0, total, n_seg)[seg] + rng.normal(scale=0.05, size=T)
    q = quat_mul(quat_exp(angles[:, None] * unit(axis)), q0)
    return np.concatenate([np.zeros((T, 3)), q], axis=1), angles


@pytest.mark.parametrize("order", [2, 3])
@pytest.mark.parametrize("total", [3 * np.pi, -2.5 * np.pi, 0.7])
def test_fixed_axis_rotation_equals_1d_lqt_of_unwrapped_angle(order, total):
    rng = np.random.default_rng(abs(int(total * 100)) + order)
    T, dt = 300, 0.01
    axis = unit(rng.normal(size=3))
    q0 = quat_exp(rng.normal(size=3))
    mu, angles = twist_targets(T, axis, total, q0, rng)
    P, lam = rot_prec_with_axis(rng, axis)
    prec = np.broadcast_to(P, (T, 6, 6))
    theta0, w0 = 0.2, 1.5  # start off the first target, already turning
    x0 = np.concatenate([np.zeros(3), quat_mul(quat_exp(theta0 * axis), q0)])
    v0 = np.concatenate([np.zeros(3), w0 * axis])
    a0 = np.concatenate([np.zeros(3), -3.0 * axis]) if order == 3 else None
    res = lqt_pose(mu, prec, dt, order=order, x0=x0, v0=v0, a0=a0)
    assert res.converged and res.iterations == 1
    ref = lqt(
        angles[:, None],
        np.full((T, 1, 1), lam),
        dt,
        order=order,
        x0=[theta0],
        v0=[w0],
        a0=[-3.0] if order == 3 else None,
    )
    expected = quat_mul(quat_exp(ref.pos[:, :1] * axis), q0)
    got = res.pose[:, 3:]
    dots = np.abs(np.sum(got * expected, axis=1))
    assert np.all(dots > 1 - 1e-12)
    # sign-continuous output, starting at x0's sign, total turn preserved
    assert np.all(np.sum(got[1:] * got[:-1], axis=1) > 0)
    np.testing.assert_allclose(res.vel[:, 3:], ref.vel * axis, atol=1e-9)
    acc_scale = max(1.0, np.abs(ref.acc).max())
    np.testing.assert_allclose(res.acc[:, 3:], ref.acc * axis, atol=1e-7 * acc_scale)
    np.testing.assert_allclose(res.pose[:, :3], 0.0, atol=1e-12)
    # the unwrapped angle of the output really turns by about `total`
    steps = R3S3.log(res.pose[:-1], res.pose[1:])[:, 3:] @ axis
    unwrapped = np.concatenate([[0.0], np.cumsum(steps)])
    np.testing.assert_allclose(unwrapped + theta0, ref.pos[:, 0], atol=1e-9)


def test_position_only_equals_euclidean_lqt():
    rng = np.random.default_rng(21)
    T, dt = 120, 0.01
    q = quat_exp(np.array([0.3, -1.2, 2.0]))
    pos = np.cumsum(rng.normal(size=(T, 3)) * 0.01, axis=0)
    mu = np.concatenate([pos, np.broadcast_to(q, (T, 4))], axis=1)
    prec = np.zeros((T, 6, 6))
    prec[:, :3, :3] = random_psd(rng, T, 3, 1e4, "full")
    prec[:, 3:, 3:] = random_psd(rng, T, 3, 1e2, "full")
    x0 = np.concatenate([pos[0] + 0.01, q])
    v0 = np.array([0.1, 0.0, -0.2, 0.0, 0.0, 0.0])
    res = lqt_pose(mu, prec, dt, x0=x0, v0=v0)
    ref = lqt(pos, prec[:, :3, :3], dt, x0=x0[:3], v0=v0[:3])
    assert res.converged and res.iterations == 1
    np.testing.assert_allclose(res.pose[:, :3], ref.pos, rtol=0, atol=1e-12)
    np.testing.assert_allclose(res.vel[:, :3], ref.vel, atol=1e-10)
    np.testing.assert_allclose(res.acc[:, :3], ref.acc, atol=1e-8)
    np.testing.assert_allclose(res.pose[:, 3:], np.broadcast_to(q, (T, 4)), atol=1e-12)
    np.testing.assert_allclose(res.vel[:, 3:], 0.0, atol=1e-12)


def precessing_targets(T, dt, total, rng):
    """Orientation turning by ``total`` about a wobbling axis, plus noisy positions."""
    tt = np.arange(T) * dt
    axes = np.stack([0.5 * np.sin(2 * tt), 0.5 * np.cos(3 * tt), np.ones(T)], 1)
    w = axes / np.linalg.norm(axes, axis=1, keepdims=True) * total / (T * dt)
    q = np.empty((T, 4))
    q[0] = quat_exp(rng.normal(size=3))
    for t in range(1, T):
        q[t] = quat_mul(quat_exp(w[t] * dt), q[t - 1])
    return np.concatenate([rng.normal(size=(T, 3)) * 0.01, q], axis=1)


def correlated_prec(rng, T, sp=0.01, sr=0.1):
    G = rng.normal(size=(6, 6))
    C = G @ G.T + 6 * np.eye(6)
    d = 1 / np.sqrt(np.diag(C))
    C = d[:, None] * C * d[None]
    s = np.array([sp] * 3 + [sr] * 3)
    return np.broadcast_to(np.linalg.inv(s[:, None] * C * s[None]), (T, 6, 6)).copy()


@pytest.mark.parametrize("order", [2, 3])
def test_general_large_rotation_converges_to_a_self_consistent_trajectory(order):
    rng = np.random.default_rng(30 + order)
    T, dt = 300, 0.01
    mu = precessing_targets(T, dt, 3 * np.pi, rng)
    prec = correlated_prec(rng, T)
    res = lqt_pose(mu, prec, dt, order=order, tol=1e-10)
    assert res.converged and res.iterations < 30
    # Lie-group consistency: Log_{x_t}(x_{t+1}) = dt v_t + dt^2/2 u_t (+ dt^3/6 j_t for order 3)
    step = R3S3.log(res.pose[:-1], res.pose[1:])
    pred = dt * res.vel[:-1] + dt**2 / 2 * res.acc[:-1]
    if order == 3:
        pred = pred + dt**3 / 6 * res.control[:-1]
    np.testing.assert_allclose(step, pred, atol=1e-9)
    # tracks the targets (errors well below the 0.1 rad / 1 cm standard deviations)
    err = R3S3.log(res.pose, mu)
    assert np.abs(err[50:, 3:]).max() < 0.3
    # total rotation kept (no unwrapping to the short way round)
    total = np.linalg.norm(np.sum(step[:, 3:], axis=0))
    assert total > 2.5 * np.pi


def test_small_rotations_agree_with_6d_euclidean_lqt():
    """Near the identity the manifold problem is the Euclidean one on (p, rotvec) to 2nd order."""
    rng = np.random.default_rng(40)
    T, dt = 150, 0.01
    rv = np.cumsum(rng.normal(size=(T, 3)), axis=0) * 1e-4
    pos = rng.normal(size=(T, 3)) * 1e-3
    mu = np.concatenate([pos, quat_exp(rv)], axis=1)
    prec = correlated_prec(rng, T)
    res = lqt_pose(mu, prec, dt, tol=1e-12)
    ref = lqt(np.concatenate([pos, rv], axis=1), prec, dt)
    np.testing.assert_allclose(res.pose[:, :3], ref.pos[:, :3], atol=1e-7)
    expected = np.concatenate([ref.pos[:, :3], quat_exp(ref.pos[:, 3:])], axis=1)
    np.testing.assert_allclose(R3S3.log(expected, res.pose)[:, 3:], 0.0, atol=1e-7)


def test_quaternion_sign_flips_do_not_change_the_result():
    rng = np.random.default_rng(50)
    T, dt = 200, 0.01
    mu = precessing_targets(T, dt, 2.2 * np.pi, rng)
    prec = correlated_prec(rng, T)
    a = lqt_pose(mu, prec, dt)
    flipped = mu.copy()
    flip = rng.random(T) < 0.5
    flip[0] = True
    flipped[flip, 3:] *= -1
    b = lqt_pose(flipped, prec, dt)
    np.testing.assert_array_equal(a.pose, b.pose)
    np.testing.assert_array_equal(a.vel, b.vel)
    assert a.pose[0, 3] >= 0  # default x0: the first target with qw >= 0


def test_gains_reuse_and_warm_start():
    rng = np.random.default_rng(60)
    T, dt = 200, 0.01
    mu = precessing_targets(T, dt, 2 * np.pi, rng)
    prec = correlated_prec(rng, T)
    a = lqt_pose(mu, prec, dt, tol=1e-11)
    g = lqt_gains(prec, dt)
    b = lqt_pose(mu, None, dt, gains=g, tol=1e-11)
    np.testing.assert_array_equal(a.pose, b.pose)
    c = lqt_pose(mu, None, dt, gains=g, init=a.pose, tol=1e-11)
    assert c.iterations < a.iterations
    np.testing.assert_allclose(R3S3.log(a.pose, c.pose), 0.0, atol=1e-9)
    with pytest.raises(ValueError, match="either precisions"):
        lqt_pose(mu, prec, dt, gains=g)
    with pytest.raises(ValueError, match="gains were computed for dt"):
        lqt_pose(mu, None, 0.02, gains=g)
    with pytest.raises(ValueError, match="gains are for T"):
        lqt_pose(mu[:-1], None, dt, gains=g)


def test_no_convergence_warns():
    rng = np.random.default_rng(70)
    T, dt = 100, 0.01
    mu = precessing_targets(T, dt, 3 * np.pi, rng)
    with pytest.warns(LQTConvergenceWarning, match="no convergence after 1 iterations"):
        res = lqt_pose(mu, correlated_prec(rng, T), dt, max_iter=1)
    assert not res.converged and res.iterations == 1


def test_pose_helpers_match_lfd_manifolds():
    """The compiled Log/Exp used inside lqt_pose follow lfd.manifolds' conventions exactly."""
    rng = np.random.default_rng(80)
    n = 400
    x = np.concatenate([rng.normal(size=(n, 3)), quat_exp(rng.normal(size=(n, 3)) * 2)], 1)
    v = rng.normal(size=(n, 6))
    v[: n // 4, 3:] = unit(rng.normal(size=3)) * (np.pi - 1e-9)  # near the cut locus
    v[n // 4 : n // 2, 3:] *= 1e-9  # tiny rotations
    v[n // 2 : n // 2 + 10, 3:] = 0.0
    y = R3S3.exp(x, v)
    np.testing.assert_allclose(_pose_exp(x, v), y, atol=1e-14)
    np.testing.assert_allclose(_pose_log(x, y), R3S3.log(x, y), atol=1e-12)
    y[::2, 3:] *= -1  # Log ignores the sign
    np.testing.assert_allclose(_pose_log(x, y), R3S3.log(x, y), atol=1e-12)


@pytest.mark.parametrize(
    "change, match",
    [
        (dict(mu_pose=np.zeros((5, 6))), r"mu_pose: expected shape \(T, 7\)"),
        (dict(mu_pose=np.tile([0, 0, 0, 1.0, 0.1, 0, 0], (5, 1))), "not a unit quaternion"),
        (dict(mu_pose=np.tile([0, 0, np.nan, 1.0, 0, 0, 0], (5, 1))), "NaN or infinite"),
        (dict(precisions=np.zeros((5, 3, 3))), r"precisions: expected shape \(5, 6, 6\)"),
        (dict(precisions=None), "give covariances= or precisions="),
        (dict(x0=np.array([0, 0, 0, 2.0, 0, 0, 0])), "x0 .quaternion part"),
        (dict(x0=np.zeros(6)), r"x0: expected shape \(7,\)"),
        (dict(v0=np.zeros(3)), r"v0: expected shape \(6,\)"),
        (dict(a0=np.zeros(6)), "a0 .initial acceleration. is a state only for order=3"),
        (dict(init=np.zeros((5, 7))), "init .quaternion part"),
        (dict(tol=0.0), "tol must be a positive number"),
        (dict(max_iter=0), "max_iter must be an integer >= 1"),
        (dict(dt=0.0), "dt must be positive"),
        (dict(gains="g", precisions=None), "gains must be an LQTGains"),
    ],
)
def test_pose_validation(change, match):
    T = 5
    kw = dict(
        mu_pose=np.tile([0, 0, 0, 1.0, 0, 0, 0], (T, 1)),
        precisions=np.broadcast_to(np.eye(6), (T, 6, 6)).copy(),
        dt=0.01,
    )
    kw.update(change)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        with pytest.raises(ValueError, match=match):
            lqt_pose(**kw)


def test_gains_object_is_reusable_type():
    g = lqt_gains(np.broadcast_to(np.eye(6), (4, 6, 6)), 0.01, order=3)
    assert isinstance(g, LQTGains) and g.order == 3 and g.T == 4 and g.D == 6


# ---------------------------------------------------------------------------------------------
# Covariances or precisions; units
# ---------------------------------------------------------------------------------------------
def random_spd(rng, T, D, scale):
    G = rng.normal(size=(T, D, D))
    return G @ np.swapaxes(G, 1, 2) * scale / D + np.eye(D) * scale * 0.1


def test_covariances_keyword_equals_inverted_precisions_bit_for_bit():
    rng = np.random.default_rng(90)
    T, D, dt = 60, 3, 0.01
    mu = rng.normal(size=(T, D))
    C = random_spd(rng, T, D, 1e-4)
    a = lqt(mu, dt=dt, covariances=C)
    b = lqt(mu, np.linalg.inv(C), dt)
    c = lqt(mu, dt=dt, precisions=np.linalg.inv(C))
    for f in a._fields:
        np.testing.assert_array_equal(getattr(a, f), getattr(b, f))
        np.testing.assert_array_equal(getattr(a, f), getattr(c, f))
    g = lqt_gains(dt=dt, covariances=C)
    np.testing.assert_array_equal(g.K, lqt_gains(np.linalg.inv(C), dt).K)
    mu_pose = precessing_targets(T, dt, 1.0, rng)
    C6 = random_spd(rng, T, 6, 1e-3)
    p = lqt_pose(mu_pose, dt=dt, covariances=C6)
    q = lqt_pose(mu_pose, np.linalg.inv(C6), dt)
    np.testing.assert_array_equal(p.pose, q.pose)


@pytest.mark.parametrize("fn", ["lqt", "lqt_gains", "lqt_pose"])
def test_exactly_one_of_covariances_and_precisions(fn):
    T = 5
    D = 6 if fn == "lqt_pose" else 2
    eye = np.broadcast_to(np.eye(D), (T, D, D)).copy()
    mu = np.tile([0, 0, 0, 1.0, 0, 0, 0], (T, 1)) if fn == "lqt_pose" else np.zeros((T, D))
    call = {
        "lqt": lambda **kw: lqt(mu, **kw),
        "lqt_gains": lambda **kw: lqt_gains(**kw),
        "lqt_pose": lambda **kw: lqt_pose(mu, **kw),
    }[fn]
    with pytest.raises(ValueError, match="exactly one of covariances= .* got both"):
        call(dt=0.01, covariances=eye, precisions=eye)
    if fn != "lqt_pose":  # lqt_pose names its third option, precomputed gains
        with pytest.raises(ValueError, match="exactly one of covariances= .* got neither"):
            call(dt=0.01)
    else:
        with pytest.raises(ValueError, match="give covariances= or precisions="):
            call(dt=0.01)
    with pytest.raises(ValueError, match="dt .the step in seconds. is required"):
        call(covariances=eye)
    with pytest.raises(ValueError, match=r"covariances\[2\] is singular"):
        bad = eye.copy()
        bad[2] = 0.0
        call(dt=0.01, covariances=bad)


def test_covariances_shape_is_checked_against_mu():
    with pytest.raises(ValueError, match=r"covariances: expected shape \(5, 2, 2\) to match mu"):
        lqt(np.zeros((5, 2)), dt=0.01, covariances=np.broadcast_to(np.eye(2), (4, 2, 2)))


@pytest.mark.parametrize("order", [2, 3])
def test_same_problem_in_millimetres_with_scale_1000_gives_the_same_trajectory(order):
    """default_r is for metres; scale = 1000 (mm) divides it by 1e6, the precisions of mm data
    are 1e-6 those of m data: the trajectory in mm is the one in m times 1000."""
    rng = np.random.default_rng(91 + order)
    T, D, dt = 80, 2, 0.01
    mu = np.cumsum(rng.normal(size=(T, D)), axis=0) * 0.01
    C = random_spd(rng, T, D, 1e-4)
    x0, v0 = rng.normal(size=D) * 0.01, rng.normal(size=D) * 0.1
    m = lqt(mu, dt=dt, covariances=C, order=order, x0=x0, v0=v0)
    mm = lqt(mu * 1e3, dt=dt, covariances=C * 1e6, order=order, x0=x0 * 1e3, v0=v0 * 1e3,
             scale=1000.0)  # fmt: skip
    np.testing.assert_allclose(mm.pos, m.pos * 1e3, rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(mm.vel, m.vel * 1e3, rtol=1e-8, atol=1e-8)
    np.testing.assert_allclose(mm.acc, m.acc * 1e3, rtol=1e-7, atol=1e-6)
    # without the scale, the defaults (tuned for metres) track mm data much more loosely
    loose = lqt(mu * 1e3, dt=dt, covariances=C * 1e6, order=order, x0=x0 * 1e3, v0=v0 * 1e3)
    assert np.abs(loose.pos - mu * 1e3).mean() > 2 * np.abs(mm.pos - mu * 1e3).mean()
    assert default_r(order, 1000.0) == default_r(order) / 1e6
    assert default_r(order, 1.0) == default_r(order)
    with pytest.raises(ValueError, match="scale must be positive"):
        default_r(order, -1.0)
