"""lfd.reference: the impedance law of eq. 3 in closed forms and against the simulation's
controller convention; the public surface of ``lfd`` (importable without MuJoCo).

The other twins of lfd.reference (batch LQT, brute-force HSMM segmentation, literal eq. 2, chain
posteriors) are the oracles of tests/test_lqt.py, tests/test_viterbi.py and tests/test_tphsmm.py.
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import lfd
from lfd.lqt import integrator_chain as compiled_chain
from lfd.manifolds import R3S3, quat_exp, quat_mul
from lfd.reference import (
    duration_log_probs,
    hsmm_viterbi_brute_force,
    impedance_force,
    integrator_chain,
    pose_error,
)
from lfd.skill import ForcefulSkill
from lfd.tphsmm import TPHSMM, Reproduction
from lfd.viterbi import hsmm_viterbi, log_duration_probs

ROOT = Path(__file__).resolve().parents[1]


def random_pose(rng, angle=np.pi):
    rv = rng.normal(size=3)
    rv *= rng.uniform(0, angle) / np.linalg.norm(rv)
    return np.concatenate([rng.normal(size=3), quat_exp(rv)])


def spd(rng, n=6, scale=100.0):
    G = rng.normal(size=(n, n))
    return G @ G.T * scale / n + np.eye(n)


# ---------------------------------------------------------------------------------------------
# pose error x_d - x: the conventions of lfd.manifolds
# ---------------------------------------------------------------------------------------------
@settings(max_examples=200, deadline=None)
@given(st.integers(0, 2**32 - 1), st.booleans())
def test_pose_error_is_the_log_map_of_lfd_manifolds(seed, flip):
    rng = np.random.default_rng(seed)
    x, x_d = random_pose(rng), random_pose(rng)
    if flip:  # the sign of a quaternion is irrelevant
        x_d[3:] *= -1
    e = pose_error(x, x_d)
    np.testing.assert_allclose(e, R3S3.log(x, x_d), atol=1e-12)
    assert np.linalg.norm(e[3:]) <= np.pi + 1e-12  # the shorter way round


def test_pose_error_matches_the_simulated_controller():
    """The controller of lfd.sim uses the same rotation error (world frame, shorter way)."""
    impedance = pytest.importorskip("lfd.sim.impedance")
    rng = np.random.default_rng(1)
    for _ in range(50):
        x, x_d = random_pose(rng), random_pose(rng)
        np.testing.assert_allclose(
            pose_error(x, x_d)[3:], impedance.orientation_error(x_d[3:], x[3:]), atol=1e-12
        )


def test_pose_error_of_a_rotation_about_an_axis_is_angle_times_axis():
    axis = np.array([1.0, -2.0, 0.5]) / np.linalg.norm([1.0, -2.0, 0.5])
    q = quat_exp(np.array([0.3, 0.1, -0.7]))
    x = np.concatenate([[0.1, 0.2, 0.3], q])
    for theta in (1e-9, 0.4, 2.0, np.pi - 1e-6):
        x_d = np.concatenate([[0.1, 0.2, 0.3], quat_mul(quat_exp(theta * axis), q)])
        np.testing.assert_allclose(pose_error(x, x_d), np.r_[0, 0, 0, theta * axis], atol=1e-12)
        x_d[3:] *= -1
        np.testing.assert_allclose(pose_error(x, x_d), np.r_[0, 0, 0, theta * axis], atol=1e-12)
    # beyond pi the shorter way is the other way round: 2 pi - theta about -axis
    x_d = np.concatenate([[0.1, 0.2, 0.3], quat_mul(quat_exp(4.0 * axis), q)])
    np.testing.assert_allclose(pose_error(x, x_d)[3:], -(2 * np.pi - 4.0) * axis, atol=1e-12)


# ---------------------------------------------------------------------------------------------
# the impedance law F = K (x_d - x) + D (xd_dot - x_dot) + Lambda xd_ddot + Omega
# ---------------------------------------------------------------------------------------------
def test_at_rest_on_the_target_only_omega_remains():
    rng = np.random.default_rng(2)
    x = random_pose(rng)
    v = rng.normal(size=6)
    K, D, Lam = spd(rng), spd(rng), spd(rng, scale=5.0)
    Omega = rng.normal(size=6)
    np.testing.assert_allclose(impedance_force(x, v, x, v, np.zeros(6), K, D), 0.0, atol=1e-12)
    np.testing.assert_allclose(
        impedance_force(x, v, x, v, np.zeros(6), K, D, Lam, Omega), Omega, atol=1e-12
    )


def test_each_term_alone():
    rng = np.random.default_rng(3)
    K, D, Lam = spd(rng), spd(rng), spd(rng, scale=5.0)
    x = random_pose(rng)
    zero = np.zeros(6)
    # a pure translation error: the spring on the linear part, F = K [dp, 0]
    x_d = x.copy()
    x_d[:3] += [0.01, -0.02, 0.005]
    np.testing.assert_allclose(
        impedance_force(x, zero, x_d, zero, zero, K, D), K @ np.r_[0.01, -0.02, 0.005, 0, 0, 0],
        atol=1e-12,
    )
    # a velocity error: the damper, F = D (xd_dot - x_dot)
    v, vd = rng.normal(size=6), rng.normal(size=6)
    np.testing.assert_allclose(impedance_force(x, v, x, vd, zero, K, D), D @ (vd - v), atol=1e-12)
    # a desired acceleration: the feed-forward through the task inertia, F = Lambda xd_ddot
    a = rng.normal(size=6)
    np.testing.assert_allclose(impedance_force(x, zero, x, zero, a, K, D, Lam), Lam @ a, atol=1e-12)


@settings(max_examples=100, deadline=None)
@given(st.integers(0, 2**32 - 1))
def test_the_law_is_the_sum_of_its_terms(seed):
    rng = np.random.default_rng(seed)
    x, x_d = random_pose(rng), random_pose(rng)
    v, vd, a, Omega = (rng.normal(size=6) for _ in range(4))
    K, D, Lam = spd(rng), spd(rng), spd(rng, scale=5.0)
    F = impedance_force(x, v, x_d, vd, a, K, D, Lam, Omega)
    expected = K @ R3S3.log(x, x_d) + D @ (vd - v) + Lam @ a + Omega
    np.testing.assert_allclose(F, expected, rtol=1e-12, atol=1e-10)


def test_closed_loop_of_a_point_mass_is_the_critically_damped_spring():
    """A mass m under F alone (Lambda = m I, Omega = 0, fixed target): m e'' + d e' + k e = 0;
    with d = 2 sqrt(k m) the error decays as e0 (1 + w t) exp(-w t), w = sqrt(k / m)."""
    m, k, dt = 2.0, 50.0, 1e-4
    d = 2 * np.sqrt(k * m)
    w = np.sqrt(k / m)
    K, D = k * np.eye(6), d * np.eye(6)
    x_d = np.array([0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0])
    x = np.array([0.05, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0])
    v = np.zeros(6)
    errors = []
    for _ in range(10_000):  # 1 s, semi-implicit Euler
        F = impedance_force(x, v, x_d, np.zeros(6), np.zeros(6), K, D)
        v = v + dt * F / m
        x[:3] = x[:3] + dt * v[:3]
        errors.append(x[0])
    t = dt * np.arange(1, 10_001)
    np.testing.assert_allclose(errors, 0.05 * (1 + w * t) * np.exp(-w * t), atol=2e-4)


# ---------------------------------------------------------------------------------------------
# the small helpers of lfd.reference against the library's
# ---------------------------------------------------------------------------------------------
def test_duration_table_and_integrator_chain_match_the_library():
    mu, sd = np.array([3.0, 10.0, 0.2]), np.array([1.0, 4.0, 2.0])
    lp, ls = duration_log_probs(mu, sd, 12)
    np.testing.assert_allclose(lp, log_duration_probs(mu, sd, 12), atol=1e-12)
    np.testing.assert_allclose(ls, log_duration_probs(mu, sd, 12, survival=True), atol=1e-12)
    for order in (2, 3):
        A1, B1 = compiled_chain(order, 0.01)
        A1r, B1r = integrator_chain(order, 0.01)
        np.testing.assert_array_equal(A1, A1r)
        np.testing.assert_array_equal(B1, B1r)


def test_brute_force_viterbi_returns_the_best_sequence():
    rng = np.random.default_rng(4)
    K, T = 3, 7
    log_pi = np.log(rng.dirichlet(np.ones(K)))
    log_trans = np.log(rng.dirichlet(np.ones(K), size=K))
    mu, sd = rng.uniform(1, 4, K), rng.uniform(0.5, 2, K)
    log_obs = rng.normal(-2, 2, (2, K))
    final = rng.normal(-2, 2, K)
    s_ref, lp_ref = hsmm_viterbi_brute_force(log_pi, log_trans, mu, sd, log_obs, T, final)
    s, lp = hsmm_viterbi(log_pi, log_trans, mu, sd, log_obs, T, log_obs_final=final,
                         return_log_prob=True)  # fmt: skip
    np.testing.assert_array_equal(s, s_ref)
    assert lp == pytest.approx(lp_ref, abs=1e-9)


# ---------------------------------------------------------------------------------------------
# the surface a researcher reaches first
# ---------------------------------------------------------------------------------------------
def test_every_public_name_resolves_without_mujoco_matplotlib_or_pandas():
    code = (
        "import sys, lfd\n"
        "assert set(lfd.__all__) == set(lfd._SURFACE) | {'__version__', 'reference'}\n"
        "for n in lfd.__all__: getattr(lfd, n)\n"
        "import lfd.lqt, lfd.attractor\n"  # the modules stay modules
        "assert callable(lfd.lqt.lqt) and callable(lfd.attractor.attractor)\n"
        "bad = [m for m in ('mujoco', 'pinocchio', 'matplotlib', 'pandas') if m in sys.modules]\n"
        "assert not bad, bad\n"
        "print(lfd.__version__)\n"
    )
    out = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True,
                         env={"PYTHONPATH": str(ROOT), "PATH": ""})  # fmt: skip
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == lfd.__version__


def test_surface_names_are_the_modules_objects():
    assert lfd.TPHSMM is TPHSMM and lfd.Reproduction is Reproduction
    assert lfd.ForcefulSkill is ForcefulSkill
    with pytest.raises(AttributeError, match="no attribute 'nope'"):
        lfd.nope  # noqa: B018
