"""Tests of lfd.skill's contact rotation: the arm's rotational input (``rotation_input="arm"``)
and the cap of the rotational stiffness by eq. 6's residuals (``residual_cap``)."""

from __future__ import annotations

import warnings

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from lfd.demo import Demo
from lfd.manifolds import R3S3, quat_exp, quat_mul
from lfd.skill import (
    CONTACT_FORCE,
    NOMINAL_TASK_INERTIA,
    RESIDUAL_CAP,
    ForcefulSkill,
    arm_rotation_inputs,
    residual_capped_stiffness,
)

DOWN = np.array([0.0, 1.0, 0.0, 0.0])


def _demo(yaw: np.ndarray, wrench: np.ndarray, twist=None, accel=None) -> Demo:
    """A demonstration at a fixed position whose tool turns about the world z axis by ``yaw``."""
    T = len(yaw)
    pose = np.empty((T, 7))
    pose[:, :3] = [0.5, 0.0, 0.2]
    for t, a in enumerate(yaw):
        pose[t, 3:] = quat_mul(quat_exp(np.array([0.0, 0.0, a])), DOWN)
    twist = np.zeros((T, 6)) if twist is None else twist
    accel = np.zeros((T, 6)) if accel is None else accel
    parts = {"object": np.broadcast_to(np.r_[0.5, 0.0, 0.1, DOWN], (T, 7)).copy()}
    return Demo(np.arange(T) * 0.01, pose, twist, accel, wrench, parts, None,
                np.zeros(T, dtype=np.int64), {"skill": "synthetic"})


def _contact_case(spread_rad: float, torque_sd: float, force_z: float = 5.0, T: int = 400,
                  seed: int = 0):
    rng = np.random.default_rng(seed)
    yaw = np.linspace(-1.0, 1.0, T) * spread_rad * np.sqrt(3.0)  # uniform: sd = spread
    wrench = np.zeros((T, 6))
    wrench[:, 2] = force_z
    wrench[:, 5] = 0.02 + torque_sd * rng.standard_normal(T)
    d = _demo(yaw, wrench)
    u = -d.wrench  # quasi-static contact: no motion term
    resp = np.ones((T, 1))
    mean = R3S3.exp(d.pose[T // 2], np.zeros(6))
    K = np.diag([1000.0, 1000.0, 1000.0, 40.0, 40.0, 40.0])[None]
    # the component's mean is where the spring holds the tool against the mean wrench
    mu = R3S3.exp(mean, np.linalg.solve(K[0], u.mean(axis=0)))
    return K, [d], [resp], [mu[None]], [u]


@settings(max_examples=25, deadline=None)
@given(spread_deg=st.floats(2.0, 30.0), torque_sd=st.floats(0.0, 0.05))
def test_residual_cap_matches_its_closed_form(spread_deg, torque_sd):
    spread = np.deg2rad(spread_deg)
    K, demos, resp, mus, u = _contact_case(spread, torque_sd)
    noise, min_spread = RESIDUAL_CAP
    out = residual_capped_stiffness(K, demos, resp, mus, u, noise, min_spread)
    # closed form: the residual about z is the yaw about its mean (the spring's torque term is
    # the same at every sample up to the torque noise, at most 40 * ... of compliance)
    S = np.linalg.inv(K[0])
    xhat = R3S3.exp(np.broadcast_to(mus[0][0], (len(u[0]), 7)), -(u[0] @ S.T))
    res = R3S3.log(xhat, demos[0].pose)[:, 5]
    cap = (np.std(demos[0].wrench[:, 5]) + noise) / np.std(res)
    expected = min(cap, 40.0)
    assert out[0, 5, 5] == pytest.approx(expected, rel=2e-2)
    # the other directions keep their stiffness, and nothing got stiffer
    np.testing.assert_allclose(np.diag(out[0])[:5], np.diag(K[0])[:5], rtol=1e-6)
    assert np.all(np.linalg.eigvalsh(out[0]) <= np.linalg.eigvalsh(K[0]).max() + 1e-9)


def test_residual_cap_leaves_small_spreads_free_motion_and_light_touches_alone():
    noise, min_spread = RESIDUAL_CAP
    K, demos, resp, mus, u = _contact_case(0.5 * min_spread, 0.0)
    np.testing.assert_allclose(residual_capped_stiffness(K, demos, resp, mus, u, noise,
                                                         min_spread), K)
    # a light touch (below CONTACT_FORCE) is not a contact, however large the turn
    K, demos, resp, mus, u = _contact_case(np.deg2rad(20.0), 0.0, force_z=0.5 * CONTACT_FORCE)
    np.testing.assert_allclose(residual_capped_stiffness(K, demos, resp, mus, u, noise,
                                                         min_spread), K)
    # free motion: the motion term dominates the wrench
    K, demos, resp, mus, u = _contact_case(np.deg2rad(20.0), 0.0)
    u_free = [x + np.array([0.0, 0.0, 100.0, 0.0, 0.0, 0.0]) for x in u]
    np.testing.assert_allclose(residual_capped_stiffness(K, demos, resp, mus, u_free, noise,
                                                         min_spread), K)


def test_arm_rotation_inputs_in_contact_and_in_free_motion():
    T = 50
    rng = np.random.default_rng(1)
    twist = 0.1 * rng.standard_normal((T, 6))
    accel = rng.standard_normal((T, 6))
    wrench = np.zeros((T, 6))
    wrench[:, 2] = 8.0
    wrench[:, 3:] = 0.01 * rng.standard_normal((T, 3))
    d = _demo(np.zeros(T), wrench, twist, accel)
    Kd = 40.0
    u = Kd * twist + accel - wrench  # eq. 5
    K = np.diag([800.0, 800.0, 800.0, 2.0, 3.0, 0.5])
    S = np.broadcast_to(np.linalg.inv(K), (T, 6, 6))
    resp = np.ones((T, 1))
    # in contact (the push dominates eq. 5's translational motion term): the arm's input
    u_c = u.copy()
    u_c[:, :3] = -wrench[:, :3] + 1e-3  # |u + f| small against |f|
    out = arm_rotation_inputs([d], [resp], [u_c], [S])[0]
    lam = NOMINAL_TASK_INERTIA
    D = 2.0 * np.sqrt(np.diag(K) * lam)  # modal critical damping of a diagonal K and Lambda
    expected = lam[3:] * accel[:, 3:] + D[3:] * twist[:, 3:] - wrench[:, 3:]
    np.testing.assert_allclose(out[:, 3:], expected, rtol=1e-9, atol=1e-12)
    np.testing.assert_array_equal(out[:, :3], u_c[:, :3])
    # in free motion eq. 5's input is kept
    u_f = u.copy()
    u_f[:, :3] = 100.0  # |u + f| far above 4 |f|: g = 1
    np.testing.assert_allclose(arm_rotation_inputs([d], [resp], [u_f], [S])[0], u_f)


def test_nominal_task_inertia_matches_the_robot_model_at_the_skills_postures():
    from lfd.sim.tasks import make

    for skill in ("press_pcb", "mount_gear", "insert_shaft", "slide_peg"):
        w = make(skill, 0).world
        q = w.q
        J = w.kinematics.jacobian(q)
        Lam = np.linalg.inv(J @ np.linalg.solve(w.kinematics.mass_matrix(q), J.T))
        ratio = NOMINAL_TASK_INERTIA / np.diag(Lam)
        assert np.all((ratio > 0.5) & (ratio < 2.0)), (skill, np.diag(Lam))


def test_contact_options_validate_save_and_load(tmp_path):
    with pytest.raises(ValueError, match="rotation_input"):
        ForcefulSkill(("object",), 2, rotation_input="unit")
    with pytest.raises(ValueError, match="residual_cap"):
        ForcefulSkill(("object",), 2, residual_cap=(0.005,))
    with pytest.raises(ValueError, match="residual_cap"):
        ForcefulSkill(("object",), 2, residual_cap=(0.005, -1.0))
    from test_skill import synthetic_demos

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        s = ForcefulSkill(("robot", "object"), 5, residual_cap=(0.01, 0.02),
                          rotation_input="eq5").fit(synthetic_demos())
    back = ForcefulSkill.load(s.save(tmp_path / "s.npz"))
    assert back.rotation_input == "eq5" and back.residual_cap == (0.01, 0.02)
    np.testing.assert_allclose(back.K, s.K)
