"""Tests of lfd.skill: learning a ForcefulSkill (paper Sec. V-A), its options, save/load."""

from __future__ import annotations

import warnings
from pathlib import Path

import numpy as np
import pytest

from lfd.attractor import control_input, simulate_virtual_system
from lfd.demo import Demo
from lfd.io import FormatError, save_archive
from lfd.manifolds import R3S3, quat_exp, quat_mul
from lfd.skill import (
    CONTACT_FORCE,
    DEFAULT_BOUNDS,
    FREE_MOTION_RATIO,
    SKILL_KIND,
    TABLE_I,
    ForcefulSkill,
    _consistent_stiffness,
    resample_demo,
    shrink_covariances,
    stiffness_report,
)
from lfd.stiffness import StiffnessBounds

DOWN = np.array([0.0, 1.0, 0.0, 0.0])  # tool pointing down


def synthetic_demos(M: int = 3, T: int = 160, seed: int = 0, *, dt: float = 0.01):
    """Demonstrations that obey eq. 5's virtual model: a start frame ("robot") and a goal frame
    ("object") that move between demonstrations; the attractor goes from the start to 1 cm
    below the goal (a push with ~8 N at K = 800 N/m), the gripper closes half-way."""
    rng = np.random.default_rng(seed)
    K = np.diag([800.0, 800.0, 800.0, 60.0, 60.0, 60.0])
    Kd = 40.0 * np.eye(6)
    demos = []
    for _ in range(M):
        start = np.concatenate([[0.5, 0.0, 0.3] + rng.uniform(-0.02, 0.02, 3), DOWN])
        yaw = quat_exp(np.array([0.0, 0.0, rng.uniform(-0.2, 0.2)]))
        goal = np.concatenate([[0.6, 0.1, 0.1] + rng.uniform(-0.02, 0.02, 3),
                               quat_mul(yaw, DOWN)])
        s = np.clip(np.arange(T) / (0.7 * T), 0.0, 1.0)
        ms = s ** 3 * (10 - 15 * s + 6 * s ** 2)
        target = goal.copy()
        target[2] -= 0.01
        y = R3S3.exp(np.broadcast_to(start, (T, 7)), ms[:, None] * R3S3.log(start, target)[None])
        f = np.zeros((T, 6))
        t_contact = int(0.75 * T)
        x, xd, xdd = simulate_virtual_system(start, y, f, K, Kd, dt=dt, substeps=10)
        # the goal surface: a reaction force f = K (x - y) once the tool reaches it (z const)
        x = x.copy()
        x[t_contact:, 2] = goal[2]
        xd = xd.copy()
        xdd = xdd.copy()
        xd[t_contact:] = 0.0
        xdd[t_contact:] = 0.0
        f[t_contact:, 2] = K[2, 2] * (x[t_contact:, 2] - y[t_contact:, 2])
        x[:, 3:] /= np.linalg.norm(x[:, 3:], axis=1, keepdims=True)
        grip = np.where(np.arange(T) < T // 2, 0.06, 0.03)
        stage = (np.arange(T) >= t_contact).astype(np.int64)
        demos.append(Demo(np.arange(T) * dt, x, xd, xdd, f,
                          {"robot": np.broadcast_to(start, (T, 7)).copy(),
                           "object": np.broadcast_to(goal, (T, 7)).copy()},
                          grip, stage, {"skill": "synthetic", "stage_names": ["move", "push"]}))
    return demos


@pytest.fixture(scope="module")
def demos():
    return synthetic_demos()


@pytest.fixture(scope="module")
def skill(demos):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return ForcefulSkill(("robot", "object"), 6, skill="synthetic").fit(demos)


def test_table_i_matches_the_paper():
    assert {k: v[1] for k, v in TABLE_I.items()} == {
        "grasp_gear": 8, "mount_gear": 18, "pick_shaft": 7, "insert_shaft": 23,
        "pick_peg": 10, "slide_peg": 24, "press_pcb": 22}
    assert TABLE_I["slide_peg"][0] == ("robot", "object")
    assert TABLE_I["insert_shaft"][0] == ("robot", "global")
    sk = ForcefulSkill.for_skill("press_pcb")
    assert sk.n_components == 22 and sk.frame_names == ("robot", "global")
    with pytest.raises(ValueError, match="unknown skill"):
        ForcefulSkill.for_skill("juggle")


def test_fit_shapes_bounds_and_times(skill, demos):
    N = skill.n_components
    assert skill.is_fitted and skill.K.shape == (N, 6, 6)
    contact = (skill.motion_term <= FREE_MOTION_RATIO * skill.force_term) & (
        skill.force_term >= CONTACT_FORCE)
    for k, K in enumerate(skill.K):
        ev_t = np.linalg.eigvalsh(K[:3, :3])
        ev_r = np.linalg.eigvalsh(K[3:, 3:])
        assert ev_t.min() >= DEFAULT_BOUNDS.trans_min * (1 - 1e-4)
        assert ev_t.max() <= DEFAULT_BOUNDS.trans_max * (1 + 1e-4)
        assert ev_r.max() <= DEFAULT_BOUNDS.rot_max * (1 + 1e-4)
        # the residual cap may lower the rotation below the bound, in contact only
        if not contact[k]:
            assert ev_r.min() >= DEFAULT_BOUNDS.rot_min * (1 - 1e-4)
        assert np.allclose(K[:3, 3:], 0.0)
    # without the cap every eigenvalue is within the bounds
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        uncapped = ForcefulSkill(("robot", "object"), 6, residual_cap=None).fit(demos)
    assert np.linalg.eigvalsh(uncapped.K[:, 3:, 3:]).min() >= DEFAULT_BOUNDS.rot_min * (1 - 1e-4)
    lt = skill.learn_times
    assert lt.attractor > 0 and lt.stiffness > 0 and lt.total >= lt.attractor + lt.stiffness
    assert len(skill.model.responsibilities) == len(demos)
    assert skill.demo_means.shape == (len(demos), N, 7)
    assert skill.stiffness_history.shape == (skill.attractor_iterations + 1, N, 6, 6)
    means, covs = skill.global_gaussians(skill.frames_from_poses(skill.demo_frames[0]))
    assert means.shape == (N, 7) and covs.shape == (N, 6, 6)
    np.testing.assert_allclose(np.linalg.norm(means[:, 3:], axis=1), 1.0, atol=1e-9)


def test_gripper_channel_and_free_motion(skill):
    # the demonstrations close the gripper half-way: the first component is open, the last a grasp
    assert skill.uses_gripper
    assert not skill.grasp[0] and skill.grasp[-1]
    assert skill.gripper_width[0] == pytest.approx(0.06, abs=1e-3)
    assert skill.gripper_width[-1] == pytest.approx(0.03, abs=1e-3)
    # the last component pushes (8 N, no motion), the first ones move
    assert not skill.free_motion[-1] and skill.free_motion[1]


def test_consistent_stiffness_recovers_a_contact_stiffness():
    """Data generated by eq. 5's model with a fixed attractor and a nearly constant contact
    force: the self-consistent residual gives back the true stiffness; with the paper's fixed
    mean (the mean of the attractors computed with K_p = 400) the stiffness along the mean
    force comes back as K_p."""
    from lfd.stiffness import optimize_stiffness

    K_true = np.diag([1500.0, 900.0, 2500.0, 120.0, 80.0, 200.0])
    T = 400
    rng = np.random.default_rng(3)
    x0 = np.array([0.5, 0.0, 0.2, *DOWN])
    y = np.broadcast_to(x0, (T, 7)).copy()
    f = np.zeros((T, 6))
    # a nearly constant push (8 N +- 1 N): what a component of a pressing stage sees
    tt = np.linspace(0.0, 1.0, T)[:, None]
    w = 2 * np.pi * np.array([2.0, 3.1, 4.3])
    f[:, :3] = 8.0 + np.sin(w * tt + rng.uniform(0, 6, 3))
    f[:, 3:] = 0.2 + 0.05 * np.sin(1.3 * w * tt + rng.uniform(0, 6, 3))
    x, xd, xdd = simulate_virtual_system(x0, y, f, K_true, 40 * np.eye(6), dt=0.01, substeps=20)
    u = control_input(xd, xdd, f, 40 * np.eye(6))
    resp = np.ones((T, 1))
    bounds = StiffnessBounds()
    res = _consistent_stiffness([x], [u], [resp], "wls", bounds)
    np.testing.assert_allclose(np.diag(res.K[0]), np.diag(K_true), rtol=0.02)
    # the paper's residual with mu = the K_p-attractor mean: biased to K_p where f ~ const
    y0 = R3S3.exp(x, u / 400.0)
    from lfd.gaussians import weighted_mean

    mu = weighted_mean(R3S3, y0)
    paper = optimize_stiffness([x], [u], [resp], [mu[None]], bounds=bounds)
    # along the mean force, the paper's residual returns K_p (the data's own mean was made with
    # it); the self-consistent one the true stiffness
    n = -u[:, :3].mean(axis=0)
    n /= np.linalg.norm(n)
    assert n @ paper.K[0, :3, :3] @ n == pytest.approx(400.0, rel=0.05)
    assert n @ res.K[0, :3, :3] @ n == pytest.approx(n @ K_true[:3, :3] @ n, rel=0.02)


def test_save_load_round_trip(skill, tmp_path):
    path = skill.save(tmp_path / "skill.npz")
    back = ForcefulSkill.load(path)
    assert back.frame_names == skill.frame_names and back.n_components == skill.n_components
    for name in ("K", "gripper_width", "grasp", "free_motion", "demo_means", "K_p", "K_d"):
        np.testing.assert_array_equal(getattr(back, name), getattr(skill, name))
    assert back.stiffness_mean == skill.stiffness_mean and back.shrinkage == skill.shrinkage
    assert back.learn_times == skill.learn_times
    fr = skill.frames_from_poses(skill.demo_frames[1])
    for a, b in zip(back.global_gaussians(fr), skill.global_gaussians(fr), strict=True):
        np.testing.assert_allclose(a, b, rtol=0, atol=1e-12)
    np.testing.assert_array_equal(back.model.log_trans, skill.model.log_trans)


def test_load_refuses_other_versions_and_kinds(skill, tmp_path):
    p = tmp_path / "v2.npz"
    save_archive(p, SKILL_KIND, 2, {"K": skill.K}, {})
    with pytest.raises(FormatError, match="version"):
        ForcefulSkill.load(p)
    q = tmp_path / "model.npz"
    skill.model.save(q)
    with pytest.raises(FormatError, match="lfd.tphsmm|kind|format"):
        ForcefulSkill.load(q)


def test_variants(demos):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        pose = ForcefulSkill(("robot", "object"), 5, use_force=False).fit(demos)
        fixed = ForcefulSkill(("robot", "object"), 5, optimize_stiffness=False).fit(demos)
        paper = ForcefulSkill(("robot", "object"), 5, stiffness_mean="model",
                              attractor_iterations=0, shrinkage=0.0,
                              bounds=StiffnessBounds(), objective="paper").fit(demos)
        euclid = ForcefulSkill(("robot", "object"), 5, manifold="euclidean").fit(demos)
    assert np.allclose(pose.K, np.diag([400.0] * 3 + [40.0] * 3)) and pose.stiffness is None
    assert np.allclose(fixed.K, fixed.K_p)
    assert paper.stiffness.objective == "paper"
    means, covs = euclid.global_gaussians(euclid.frames_from_poses(euclid.demo_frames[0]))
    np.testing.assert_allclose(np.linalg.norm(means[:, 3:], axis=1), 1.0, atol=1e-12)
    assert np.all(np.linalg.eigvalsh(covs) > 0)
    # the pose model's first component starts at the demonstrated start pose
    m0, _ = pose.global_gaussians(pose.frames_from_poses(pose.demo_frames[0]))
    assert np.linalg.norm(m0[0, :3] - demos[0].pose[0, :3]) < 0.02
    with pytest.raises(ValueError, match="stiffness_mean"):
        ForcefulSkill(("robot",), 3, stiffness_mean="median")
    with pytest.raises(ValueError, match="shrinkage"):
        ForcefulSkill(("robot",), 3, shrinkage=1.5)


def test_missing_frame_is_a_clear_error(demos):
    with pytest.raises(ValueError, match="task frame.*'global'"):
        ForcefulSkill(("robot", "global"), 4).fit(demos)


def test_shrink_covariances():
    rng = np.random.default_rng(0)
    A = rng.normal(size=(5, 6, 6))
    C = A @ np.swapaxes(A, 1, 2) + 1e-3 * np.eye(6)
    np.testing.assert_array_equal(shrink_covariances(C, 0.0), C)
    S1 = shrink_covariances(C, 1.0)
    assert np.allclose(S1[:, :3, 3:], 0.0)
    for k in range(5):
        np.testing.assert_allclose(S1[k, :3, :3], np.trace(C[k, :3, :3]) / 3 * np.eye(3))
    S = shrink_covariances(C, 0.6)
    np.testing.assert_allclose(np.trace(S, axis1=1, axis2=2), np.trace(C, axis1=1, axis2=2))
    assert np.all(np.linalg.eigvalsh(S) > 0)


def test_resample_demo():
    d = synthetic_demos(M=1, T=60, dt=0.005)[0]
    r = resample_demo(d, 0.01)
    assert r.T == 30 and np.allclose(np.diff(r.t), 0.01)
    np.testing.assert_allclose(r.pose[::1], d.pose[::2], atol=1e-12)
    assert r.meta["resampled_from_dt"] == pytest.approx(0.005)
    assert resample_demo(r, 0.01) is r


@pytest.mark.sim
def test_learn_from_the_teacher_and_report_stiffness():
    """Two demonstrations of grasp_gear from the simulated teacher: learning works on real
    multi-modal data and the stiffness report compares with the teacher's truth per stage."""
    from lfd.sim.tasks import make
    from lfd.sim.teacher import demonstrate

    demos = [demonstrate(make("grasp_gear", 100 + i, plant="ideal"), 7 + i) for i in range(2)]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        sk = ForcefulSkill.for_skill("grasp_gear").fit(demos)
    rep = stiffness_report(sk, demos)
    assert [r["stage"] for r in rep] == demos[0].meta["stage_names"]
    covered = sorted(c for r in rep for c in r["components"])
    assert covered == list(range(sk.n_components))
    for r in rep:
        if r["components"]:
            assert r["rel_err_trans"] >= 0 and len(r["eig_trans_true"]) == 3
    assert sk.uses_gripper and sk.grasp.any() and not sk.grasp[0]


def test_stiffness_prior_option_saves_and_loads(demos, tmp_path):
    """The MAP prior is an option of the skill (default none, lfd.skill.DEFAULT_PRIOR), refused
    with the paper objective, and kept by save/load."""
    from lfd.skill import DEFAULT_PRIOR
    from lfd.stiffness import StiffnessPrior

    assert ForcefulSkill(("robot", "object"), 6).stiffness_prior is DEFAULT_PRIOR
    assert ForcefulSkill(("robot", "object"), 6, objective="paper").stiffness_prior is None
    with pytest.raises(ValueError, match="wls objective only"):
        ForcefulSkill(("robot", "object"), 6, objective="paper",
                      stiffness_prior=StiffnessPrior())
    with pytest.raises(ValueError, match="stiffness_prior"):
        ForcefulSkill(("robot", "object"), 6, stiffness_prior="strong")
    prior = StiffnessPrior(K_trans=500.0, K_rot=50.0, var_trans=2.0, var_rot=0.5)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        sk = ForcefulSkill(("robot", "object"), 6, stiffness_prior=prior).fit(demos)
    assert sk.stiffness.prior == prior and np.all(sk.stiffness.prior_weight > 0)
    back = ForcefulSkill.load(sk.save(tmp_path / "prior.npz"))
    assert back.stiffness_prior == prior
    np.testing.assert_array_equal(back.K, sk.K)


def test_a_learning_does_not_depend_on_what_the_process_learned_before():
    """The stiffness programs are cached per process and their later solves update the solver's
    data; each learning starts with fresh solvers (lfd.stiffness.reset_solvers), so that a
    worker that learned other skills first returns the same skill as a fresh process. The
    paper's objective (ill-posed: many minimisers) shows any difference at once."""
    from lfd.demo import load_demos

    demos = load_demos(Path(__file__).resolve().parents[1] / "data" / "demos" / "insert_shaft")
    first = ForcefulSkill.for_skill("insert_shaft", objective="paper").fit(demos).K
    ForcefulSkill.for_skill("insert_shaft").fit(demos)
    ForcefulSkill.for_skill("insert_shaft", objective="paper", n_components=6).fit(demos)
    again = ForcefulSkill.for_skill("insert_shaft", objective="paper").fit(demos).K
    assert np.array_equal(first, again)
