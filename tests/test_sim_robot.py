"""Tests of lfd.sim: the Panda in MuJoCo and Pinocchio, the impedance controller, the World.

The MuJoCo/Pinocchio agreement tests are the guard of the one-URDF design (the book's
Implementation notes, "The robot and the controller's model": the controller's model must be the
simulated robot unless a mismatch is introduced on purpose).
"""

from __future__ import annotations

import mujoco
import numpy as np
import pinocchio as pin
import pytest

from lfd.manifolds import quat_from_xyzw, quat_to_xyzw
from lfd.sim.bench import sim_rtf
from lfd.sim.impedance import (
    DEFAULT_STIFFNESS,
    CartesianImpedanceController,
    critical_damping,
    orientation_error,
    stiffness_matrix,
)
from lfd.sim.robot import (
    ARMATURE,
    FINGER_LOCK,
    FT_SITE,
    GRASP_FORCE_MAX,
    Q_HOME,
    TCP_SITE,
    TORQUE_LIMITS,
    PandaModel,
    PinocchioPanda,
    attach_panda,
    panda_mjcf,
    panda_urdf_path,
    pose_from_homogeneous,
    pose_to_se3,
    se3_to_pose,
)
from lfd.sim.world import World, workcell_spec

pytestmark = pytest.mark.sim

TILTED_BASE = np.array(
    [0.3, -0.2, 0.1, *(np.r_[np.cos(0.4), 0.0, 0.6 * np.sin(0.4), 0.8 * np.sin(0.4)])]
)


def quat_mul(a, b):
    """Hamilton product of (w, x, y, z) quaternions (test-local reference)."""
    w1, v1 = a[0], np.asarray(a[1:])
    w2, v2 = b[0], np.asarray(b[1:])
    return np.r_[w1 * w2 - v1 @ v2, w1 * v2 + w2 * v1 + np.cross(v1, v2)]


def quat_exp(r):
    """Unit quaternion (w, x, y, z) of the rotation vector r."""
    a = np.linalg.norm(r)
    if a < 1e-15:
        return np.array([1.0, 0.0, 0.0, 0.0])
    return np.r_[np.cos(a / 2), np.sin(a / 2) * np.asarray(r) / a]


@pytest.fixture(scope="module")
def world():
    return World.empty()


# ----------------------------------------------------------------------------------------------
# Conventions at the Pinocchio boundary
# ----------------------------------------------------------------------------------------------


def test_quaternion_order_at_pinocchio_boundary():
    # 90 deg about z: (w, x, y, z) = (cos 45, 0, 0, sin 45); Eigen's coeffs() are (x, y, z, w).
    R = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
    coeffs = pin.Quaternion(R).coeffs()
    np.testing.assert_allclose(coeffs, [0, 0, np.sqrt(0.5), np.sqrt(0.5)], atol=1e-15)
    np.testing.assert_allclose(
        quat_from_xyzw(coeffs), [np.sqrt(0.5), 0, 0, np.sqrt(0.5)], atol=1e-15
    )
    pose = se3_to_pose(pin.SE3(R, np.array([1.0, 2.0, 3.0])))
    np.testing.assert_allclose(pose, [1, 2, 3, np.sqrt(0.5), 0, 0, np.sqrt(0.5)], atol=1e-15)
    # MuJoCo agrees on (w, x, y, z).
    q_mj = np.zeros(4)
    mujoco.mju_mat2Quat(q_mj, R.ravel())
    np.testing.assert_allclose(q_mj, pose[3:], atol=1e-15)


def test_pose_roundtrip_and_fast_path():
    rng = np.random.default_rng(3)
    for _ in range(50):
        q = rng.normal(size=4)
        q /= np.linalg.norm(q)
        pose = np.r_[rng.normal(size=3), q]
        M = pose_to_se3(pose)
        back = se3_to_pose(M)
        if back[3:] @ pose[3:] < 0:
            back[3:] *= -1
        np.testing.assert_allclose(back, pose, atol=1e-14)
        fast = np.empty(7)
        pose_from_homogeneous(M.homogeneous, fast)
        if fast[3:] @ pose[3:] < 0:
            fast[3:] *= -1
        np.testing.assert_allclose(fast, pose, atol=1e-14)
        np.testing.assert_allclose(quat_to_xyzw(quat_from_xyzw(q)), q)
    with pytest.raises(ValueError):
        quat_from_xyzw([1.0, 0.0, 0.0])


# ----------------------------------------------------------------------------------------------
# The robot model: MuJoCo vs Pinocchio
# ----------------------------------------------------------------------------------------------


def test_robot_model_contents():
    assert panda_urdf_path().is_file()
    pm = PandaModel.build()
    m = pm.model
    arm = [m.actuator(f"panda_joint{i}").id for i in range(1, 8)]
    np.testing.assert_array_equal(m.actuator_ctrlrange[arm, 1], TORQUE_LIMITS)
    np.testing.assert_array_equal(m.actuator_forcerange[arm, 1], TORQUE_LIMITS)
    np.testing.assert_array_equal(m.dof_armature[pm.joint_dof_ids()], ARMATURE)
    np.testing.assert_array_equal(pm.kinematics.model.armature, ARMATURE)
    assert m.actuator_forcerange[m.actuator("panda_gripper").id, 1] == GRASP_FORCE_MAX
    assert {m.sensor(i).name for i in range(m.nsensor)} == {"ft_force", "ft_torque"}
    # No robot self-collision, but robot geoms collide with default (contype 1) geoms.
    ct, ca = m.geom_contype, m.geom_conaffinity
    assert np.all((ct[:, None] & ca[None, :]) | (ct[None, :] & ca[:, None]) == 0)
    assert np.all(ca & 1)
    # TCP 0.1034 m along the hand z-axis from the F/T site.
    d = mujoco.MjData(m)
    mujoco.mj_kinematics(m, d)
    tcp, ft = m.site(TCP_SITE).id, m.site(FT_SITE).id
    R = d.site_xmat[ft].reshape(3, 3)
    np.testing.assert_allclose(
        R.T @ (d.site_xpos[tcp] - d.site_xpos[ft]), [0, 0, 0.1034], atol=1e-15
    )


@pytest.mark.parametrize("base", [None, TILTED_BASE], ids=["base_identity", "base_tilted"])
def test_mujoco_and_pinocchio_agree(base):
    """Pose, Jacobian, mass matrix (with armature) and bias at 25 random states, <= 1e-10."""
    pm = PandaModel.build(base_pose=base)
    m, kin = pm.model, pm.kinematics
    d = mujoco.MjData(m)
    qa, va = pm.joint_qpos_ids(), pm.joint_dof_ids()
    fq = [m.jnt_qposadr[m.joint(n).id] for n in ("panda_finger_joint1", "panda_finger_joint2")]
    rng = np.random.default_rng(20211)
    worst = dict.fromkeys(("pos", "quat", "J", "M", "bias"), 0.0)
    for _ in range(25):
        q = rng.uniform(kin.q_lower, kin.q_upper)
        qd = rng.normal(scale=1.5, size=7)
        d.qpos[:] = 0.0
        d.qvel[:] = 0.0
        d.qpos[qa] = q
        d.qpos[fq] = FINGER_LOCK
        d.qvel[va] = qd
        mujoco.mj_forward(m, d)
        for site in (TCP_SITE, FT_SITE):
            sid = m.site(site).id
            pose = kin.frame_pose(q, site)
            q_mj = np.zeros(4)
            mujoco.mju_mat2Quat(q_mj, d.site_xmat[sid])
            if q_mj @ pose[3:] < 0:
                q_mj = -q_mj
            jp, jr = np.zeros((3, m.nv)), np.zeros((3, m.nv))
            mujoco.mj_jacSite(m, d, jp, jr, sid)
            worst["pos"] = max(worst["pos"], np.abs(pose[:3] - d.site_xpos[sid]).max())
            worst["quat"] = max(worst["quat"], np.abs(pose[3:] - q_mj).max())
            J_mj = np.vstack([jp, jr])[:, va]
            worst["J"] = max(worst["J"], np.abs(kin.jacobian(q, site) - J_mj).max())
        M = np.zeros((m.nv, m.nv))
        mujoco.mj_fullM(m, d, M)
        worst["M"] = max(worst["M"], np.abs(kin.mass_matrix(q) - M[np.ix_(va, va)]).max())
        worst["bias"] = max(worst["bias"], np.abs(kin.bias(q, qd) - d.qfrc_bias[va]).max())
    for k, v in worst.items():
        assert v < 1e-10, f"{k} differs by {v:.3e}"


def test_pinocchio_jdot_qdot_is_classical_acceleration():
    """The controller's Jdot qdot (classical acceleration at zero qdd) vs finite differences."""
    kin = PinocchioPanda()
    model, data = kin.model, kin.model.createData()
    rng = np.random.default_rng(5)
    for _ in range(5):
        q = rng.uniform(kin.q_lower + 0.2, kin.q_upper - 0.2)
        qd = rng.normal(size=7)
        pin.computeAllTerms(model, data, q, qd)
        a = pin.getFrameClassicalAcceleration(
            model, data, kin.tcp_frame, pin.LOCAL_WORLD_ALIGNED
        ).vector
        h = 1e-6
        fd = (kin.jacobian(q + h * qd) @ qd - kin.jacobian(q - h * qd) @ qd) / (2 * h)
        np.testing.assert_allclose(a, fd, atol=1e-6)


def test_attach_with_prefix_and_base_pose():
    scene = workcell_spec(robot=False)
    attach_panda(scene, base_pose=TILTED_BASE, prefix="r1/")
    w = World.from_spec(scene, prefix="r1/")
    np.testing.assert_allclose(w.base_pose[:3], TILTED_BASE[:3], atol=1e-15)
    obs = w.observe()
    true = w.tcp_pose_true()
    assert np.abs(obs.tcp_pose[:3] - true[:3]).max() < 1e-12
    assert abs(abs(obs.tcp_pose[3:] @ true[3:]) - 1) < 1e-12
    with pytest.raises(ValueError, match="prefix"):
        World(w.model, prefix="r2/")


def test_attach_without_prefix_is_quiet(tmp_path, monkeypatch, recwarn):
    """No MUJOCO_LOG.TXT and no warning for the intended prefix-less attachment."""
    monkeypatch.chdir(tmp_path)
    scene = workcell_spec(robot=False)
    attach_panda(scene)
    w = World.from_spec(scene)
    assert not (tmp_path / "MUJOCO_LOG.TXT").exists()
    assert not [r for r in recwarn if "prefix" in str(r.message)]
    np.testing.assert_allclose(
        w.observe().tcp_pose, PinocchioPanda().frame_pose(Q_HOME), atol=1e-12
    )


def test_mjcf_string_compiles():
    xml = panda_mjcf()
    m = mujoco.MjModel.from_xml_string(xml)
    assert m.nu == 8 and m.nsensor == 2


# ----------------------------------------------------------------------------------------------
# Impedance controller: the law itself
# ----------------------------------------------------------------------------------------------


def test_orientation_error():
    rng = np.random.default_rng(11)
    for _ in range(20):
        q = rng.normal(size=4)
        q /= np.linalg.norm(q)
        r = rng.normal(size=3)
        r *= rng.uniform(0, 3.0) / np.linalg.norm(r)
        q_d = quat_mul(quat_exp(r), q)  # world-frame rotation r applied to q
        np.testing.assert_allclose(orientation_error(q_d, q), r, atol=1e-10)
        np.testing.assert_allclose(orientation_error(-q_d, q), r, atol=1e-10)  # shorter of q/-q
        np.testing.assert_allclose(orientation_error(q_d, -q), r, atol=1e-10)
    # Beyond pi the shorter way round is taken.
    r = np.array([0.0, 0.0, 1.5 * np.pi])
    np.testing.assert_allclose(
        orientation_error(quat_exp(r), [1, 0, 0, 0]), [0, 0, -0.5 * np.pi], atol=1e-12
    )


def _reference_torque(kin, q, qd, pose_d, v_d, a_d, K, D, q0, k0, d0, reg):
    """Straightforward numpy implementation of the module docstring's equations."""
    model, data = kin.model, kin.model.createData()
    pin.computeAllTerms(model, data, q, qd)
    pin.updateFramePlacements(model, data)
    fid = kin.tcp_frame
    J = pin.getFrameJacobian(model, data, fid, pin.LOCAL_WORLD_ALIGNED)
    jdqd = pin.getFrameClassicalAcceleration(model, data, fid, pin.LOCAL_WORLD_ALIGNED).vector
    M = np.triu(data.M) + np.triu(data.M, 1).T
    c = data.nle - data.g
    T = data.oMf[fid]
    R_d = pose_to_se3(pose_d).rotation
    e = np.r_[pose_d[:3] - T.translation, pin.log3(R_d @ T.rotation.T)]
    Minv = np.linalg.inv(M)
    Lam = np.linalg.inv(J @ Minv @ J.T + reg * np.eye(6))
    Jbar = Minv @ J.T @ Lam
    Omega = Jbar.T @ c - Lam @ jdqd
    F = K @ e + D @ (v_d - J @ qd) + Lam @ a_d + Omega
    N = np.eye(7) - Jbar @ J
    tau0 = k0 * (q0 - q) - d0 * qd
    return J.T @ F + N.T @ (tau0 + c) + data.g, F


def test_controller_matches_reference_equations():
    kin = PinocchioPanda()
    rng = np.random.default_rng(7)
    for _ in range(10):
        ctrl = CartesianImpedanceController(
            kin, torque_limits=np.full(7, 1e9), torque_rate_limit=1e12
        )
        q = rng.uniform(kin.q_lower + 0.3, kin.q_upper - 0.3)
        qd = rng.normal(size=7)
        A = rng.normal(size=(6, 6))
        K = A @ A.T + 50 * np.eye(6)
        B = rng.normal(size=(6, 6))
        D = B @ B.T
        x = kin.frame_pose(q)
        qd_quat = quat_mul(quat_exp(rng.normal(scale=0.3, size=3)), x[3:])
        pose_d = np.r_[x[:3] + rng.normal(scale=0.05, size=3), qd_quat]
        v_d, a_d = rng.normal(size=6), rng.normal(size=6)
        q0, k0 = rng.uniform(kin.q_lower, kin.q_upper), rng.uniform(1, 20, size=7)
        d0 = rng.uniform(0, 5, size=7)
        ctrl.set_nullspace(q0, k0, d0)
        ctrl.set_target(pose_d, v_d, a_d, K, D)
        tau = ctrl.torque(q, qd).copy()
        tau_ref, F_ref = _reference_torque(kin, q, qd, pose_d, v_d, a_d, K, D, q0, k0, d0, 1e-6)
        np.testing.assert_allclose(tau, tau_ref, rtol=1e-9, atol=1e-8)
        np.testing.assert_allclose(ctrl.task_force, F_ref, rtol=1e-9, atol=1e-8)


def test_torque_saturation_and_rate_limit():
    kin = PinocchioPanda()
    ctrl = CartesianImpedanceController(kin)
    x = kin.frame_pose(Q_HOME)
    far = x.copy()
    far[:3] += [0.4, 0.3, -0.3]
    ctrl.set_target(far, K=stiffness_matrix(5000.0, 300.0))
    g = kin.gravity(Q_HOME)
    prev = np.zeros(7)  # rate limit acts on tau - g, starting from 0 after reset
    for _ in range(200):
        tau = ctrl.torque(Q_HOME, np.zeros(7)).copy()
        assert np.all(np.abs(tau) <= TORQUE_LIMITS + 1e-12)
        assert np.all(np.abs((tau - g) - prev) <= 1000.0 * 1e-3 + 1e-12)
        prev = tau - g
    # After enough steps the saturation is active on some joint.
    assert np.any(np.isclose(np.abs(tau), TORQUE_LIMITS))


def test_critical_damping():
    K = DEFAULT_STIFFNESS
    np.testing.assert_allclose(critical_damping(K), np.diag([40.0] * 3 + [2 * np.sqrt(40)] * 3))
    A = np.random.default_rng(1).normal(size=(6, 6))
    K = A @ A.T + np.eye(6)
    D = critical_damping(K)
    np.testing.assert_allclose(D @ D, 4 * K, rtol=1e-10, atol=1e-10)


# ----------------------------------------------------------------------------------------------
# Closed loop in the World
# ----------------------------------------------------------------------------------------------


def test_holds_pose_against_gravity(world):
    world.reset()
    x0 = world.observe().tcp_pose
    world.step(1000)
    obs = world.observe()
    assert np.linalg.norm(obs.tcp_pose[:3] - x0[:3]) < 1e-3
    assert np.linalg.norm(orientation_error(x0[3:], obs.tcp_pose[3:])) < 0.01
    # Free space, at rest: the calibrated sensor reads ~0 (tool gravity removed).
    assert np.abs(obs.wrench).max() < 0.05
    # Another configuration, arm stretched out sideways.
    q1 = np.array([0.8, 0.3, -0.4, -1.6, 0.3, 1.9, 0.2])
    world.reset(q1)
    x1 = world.observe().tcp_pose
    world.step(1000)
    obs = world.observe()
    assert np.linalg.norm(obs.tcp_pose[:3] - x1[:3]) < 1e-3
    assert np.linalg.norm(orientation_error(x1[3:], obs.tcp_pose[3:])) < 0.01
    assert np.abs(obs.wrench).max() < 0.05
    assert np.all(np.isfinite(obs.q)) and np.all(np.isfinite(obs.tau))


def test_tracks_a_small_step(world):
    world.reset()
    x0 = world.observe().tcp_pose
    target = x0.copy()
    target[:3] += [0.02, -0.01, 0.015]
    target[3:] = quat_mul(quat_exp([0.0, 0.0, 0.1]), x0[3:])
    world.command(target)
    world.step(3000)
    obs = world.observe()
    assert np.linalg.norm(obs.tcp_pose[:3] - target[:3]) < 1e-3
    assert np.linalg.norm(orientation_error(target[3:], obs.tcp_pose[3:])) < 0.01
    assert np.linalg.norm(obs.tcp_twist) < 1e-2


@pytest.mark.parametrize(
    "k, force, below_sensor", [(400.0, 10.0, True), (250.0, -8.0, True), (400.0, 6.0, False)]
)
def test_push_in_free_space_gives_f_over_k(world, k, force, below_sensor):
    world.reset()
    x0 = world.observe().tcp_pose
    world.command(x0, K=stiffness_matrix([k, 400.0, 400.0], 40.0))
    world.apply_tcp_wrench([force, 0, 0, 0, 0, 0], below_sensor=below_sensor)
    world.step(4000)
    obs = world.observe()
    dx = obs.tcp_pose[:3] - x0[:3]
    assert abs(dx[0] - force / k) < 0.1 * abs(force / k)
    assert np.abs(dx[1:]).max() < 0.1 * abs(force / k)
    # The force acts through the TCP: no moment, the orientation is held (a lever-arm error of
    # the above-sensor application would tilt the tool by ~0.03 rad).
    assert np.linalg.norm(orientation_error(x0[3:], obs.tcp_pose[3:])) < 2e-3
    if below_sensor:  # a push on the tool: environment -> tool = the applied wrench
        assert abs(obs.wrench[0] - force) < 0.05 * abs(force)
        assert np.abs(obs.wrench[3:]).max() < 0.05  # torque about the TCP: the force acts there
    else:  # applied above the sensor (teacher's handle): the sensor does not see it
        assert np.abs(obs.wrench).max() < 0.05
    world.apply_tcp_wrench(np.zeros(6))


def test_ft_sensor_in_quasi_static_contact():
    """Pressing on a fixed box: the F/T reading equals minus the commanded force to < 1 N."""
    x0 = PinocchioPanda().frame_pose(Q_HOME)
    box_top = 0.2
    spec = workcell_spec()
    box = spec.worldbody.add_geom()
    box.name = "box"
    box.type = mujoco.mjtGeom.mjGEOM_BOX
    box.size = [0.06, 0.06, 0.01]
    box.pos = [x0[0], x0[1], box_top - 0.01]  # fixed (static) box under the TCP
    w = World.from_spec(spec)
    np.testing.assert_allclose(w.observe().tcp_pose, x0, atol=1e-12)
    target = x0.copy()
    target[2] = box_top - 0.04  # 4 cm "inside" the box: ~16 N at 400 N/m
    for i in range(1500):  # smooth approach
        s = min(1.0, i / 1200)
        p = x0.copy()
        p[2] = x0[2] + (10 * s**3 - 15 * s**4 + 6 * s**5) * (target[2] - x0[2])
        w.command(p)
        w.step(1)
    w.step(1500)
    obs = w.observe()
    F = w.controller.task_force
    assert w.data.ncon > 0
    assert 10.0 < obs.wrench[2] < 25.0
    assert np.abs(obs.wrench[:3] + F[:3]).max() < 1.0
    assert np.abs(obs.wrench[3:] + F[3:]).max() < 0.1


def test_ft_noise_is_seeded_with_the_documented_std():
    stds = []
    for _ in range(2):
        w = World.empty(ft_noise=(0.5, 0.02), seed=42)
        samples = []
        for _ in range(400):
            w.step(5)
            samples.append(w.observe().wrench)
        stds.append(np.std(samples, axis=0))
    np.testing.assert_array_equal(stds[0], stds[1])
    np.testing.assert_allclose(stds[0][:3], 0.5, rtol=0.25)
    np.testing.assert_allclose(stds[0][3:], 0.02, rtol=0.25)


def test_teaching_mode(world):
    world.reset()
    x0 = world.observe().tcp_pose
    world.set_teaching(True)
    world.step(1000)
    assert np.linalg.norm(world.observe().tcp_pose[:3] - x0[:3]) < 1e-3
    with pytest.raises(RuntimeError, match="teaching"):
        world.command(x0)
    # The teacher pulls along +y at a handle above the sensor: the robot follows.
    world.apply_tcp_wrench([0, 5.0, 0, 0, 0, 0], below_sensor=False)
    world.step(300)
    obs = world.observe()
    dx = obs.tcp_pose[:3] - x0[:3]
    # Along the force (not exactly: the acceleration is Lambda^-1 F, Lambda anisotropic).
    assert dx[1] > 0.01 and dx[1] / np.linalg.norm(dx) > 0.9
    world.apply_tcp_wrench(np.zeros(6))
    world.set_teaching(False)  # holds where the teacher left it
    x1 = world.observe().tcp_pose
    world.step(1000)
    assert np.linalg.norm(world.observe().tcp_pose[:3] - x1[:3]) < 0.02


def test_gripper_grasps_and_lifts_a_part():
    spec = workcell_spec()
    part = spec.worldbody.add_body()
    part.name = "part"
    part.pos = [0.45, 0.0, 0.03]
    part.add_freejoint()
    g = part.add_geom()
    g.type = mujoco.mjtGeom.mjGEOM_BOX
    g.size = [0.02, 0.02, 0.03]
    g.mass = 0.2
    w = World.from_spec(spec)

    def move(target, seconds):
        # min-jerk with its velocity fed forward: the damping (critical for the arm's inertia)
        # acts on the tracking error, not against the motion
        start = w.observe().tcp_pose
        n = int(seconds / w.dt)
        for i in range(n):
            s = min(1.0, i / (0.8 * n))
            ds = (30 * s**2 - 60 * s**3 + 30 * s**4) / (0.8 * seconds) if i < 0.8 * n else 0.0
            p = target.copy()
            p[:3] = start[:3] + (10 * s**3 - 15 * s**4 + 6 * s**5) * (target[:3] - start[:3])
            w.command(p, np.concatenate([ds * (target[:3] - start[:3]), np.zeros(3)]))
            w.step(1)

    tgt = w.observe().tcp_pose
    tgt[:3] = [0.45, 0.0, 0.10]
    move(tgt, 1.2)
    tgt[2] = 0.035
    move(tgt, 1.2)
    w.set_gripper(0.0, force=40.0)
    w.step(500)
    assert 0.036 < w.gripper_width < 0.041
    tgt[2] = 0.15
    move(tgt, 1.2)
    w.step(1000)
    assert w.body_pose("part")[2] > 0.13
    # The sensor now weighs the part (~0.2 kg * 9.81 m/s^2 downwards).
    assert abs(w.observe().wrench[2] + 0.2 * 9.81) < 0.3


# ----------------------------------------------------------------------------------------------
# Input validation
# ----------------------------------------------------------------------------------------------


def test_input_validation(world):
    world.reset()
    x = world.observe().tcp_pose
    bad_K = np.diag([400.0, 400, 400, 40, 40, -1])
    cases = [
        (lambda: world.command(x[:6]), "7-vector"),
        (lambda: world.command(np.r_[x[:3], 1.0, 0.1, 0, 0]), "not unit"),
        (lambda: world.command(np.r_[np.nan, x[1:]]), "NaN"),
        (lambda: world.command(x, twist=np.zeros(5)), "twist"),
        (lambda: world.command(x, accel=np.full(6, np.inf)), "accel"),
        (lambda: world.command(x, K=bad_K), "positive definite"),
        (lambda: world.command(x, K=np.triu(np.ones((6, 6))) + 10 * np.eye(6)), "symmetric"),
        (lambda: world.command(x, K=np.eye(3)), "6x6"),
        (lambda: world.command(x, K=DEFAULT_STIFFNESS, D=-np.eye(6)), "semi-definite"),
        (lambda: world.set_gripper(0.1), "width"),
        (lambda: world.set_gripper(0.02, force=100.0), "force"),
        (lambda: world.apply_tcp_wrench([1.0, 2.0]), "wrench"),
        (lambda: world.reset(np.full(7, 5.0)), "joint limits"),
        (lambda: world.set_nullspace(stiffness=-1.0), "stiffness"),
        (lambda: orientation_error([1, 0, 0, 0], [2, 0, 0, 0]), "unit"),
        (lambda: PinocchioPanda(base_pose=[0, 0, 0, 2, 0, 0, 0]), "not unit"),
        (lambda: World.empty(ft_cutoff=0.0), "ft_cutoff"),
    ]
    for fn, match in cases:
        with pytest.raises(ValueError, match=match):
            fn()
    # A rejected command leaves the previous target in place.
    np.testing.assert_allclose(world.controller.target_pose, x)
    ctrl = CartesianImpedanceController(PinocchioPanda())
    with pytest.raises(RuntimeError, match="set_target"):
        ctrl.torque(Q_HOME, np.zeros(7))


def test_sim_rtf_runs():
    """Smoke test only: performance is measured in benchmarks (``lfd bench``), never asserted."""
    rtf = sim_rtf(0.05)
    assert np.isfinite(rtf) and rtf > 0
