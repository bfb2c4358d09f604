"""Tests of lfd.execution: online Viterbi, the executor (Alg. 1), traces; Fig. 7 disturbances."""

from __future__ import annotations

import warnings
from types import SimpleNamespace

import numpy as np
import pytest
from test_skill import synthetic_demos

import lfd.execution as ex_mod
from lfd.execution import (
    ExecutionConfig,
    ExecutionTrace,
    OnlineViterbi,
    SkillExecutor,
    critical_damping_inertia,
    feedforward_gains,
)
from lfd.manifolds import R3S3
from lfd.skill import DT, ForcefulSkill
from lfd.viterbi import hsmm_viterbi, sequence_log_prob


# ---------------------------------------------------------------------------------------------
# The online Viterbi equals the batch one (eq. 2)
# ---------------------------------------------------------------------------------------------
def test_online_viterbi_equals_hsmm_viterbi():
    rng = np.random.default_rng(1)
    n = 0
    for _ in range(120):
        K = int(rng.integers(1, 6))
        T = int(rng.integers(2, 30))
        log_pi = np.log(rng.dirichlet(np.ones(K)))
        lt = np.log(rng.dirichlet(np.ones(K), size=K))
        if rng.random() < 0.5:
            lt[rng.random((K, K)) < 0.3] = -np.inf
        dm, ds = rng.uniform(1, 10, K), rng.uniform(0.5, 4, K)
        D = int(rng.integers(1, T + 1)) if rng.random() < 0.5 else None
        lo = 2.0 * rng.normal(size=(T, K))
        fin = rng.normal(size=K) if rng.random() < 0.7 else None
        ov = OnlineViterbi(log_pi, lt, dm, ds, T, max_duration=D)
        ov.set_final(fin)
        for t in range(1, T):
            ov.observe(lo[t - 1])
            try:
                s_ref, lp_ref = hsmm_viterbi(log_pi, lt, dm, ds, lo[:t], T, log_obs_final=fin,
                                             max_duration=ov.D, return_log_prob=True)
            except ValueError:
                with pytest.raises(ValueError):
                    ov.plan()
                continue
            s, lp, start = ov.plan()
            full = ov.full_sequence()
            own = sequence_log_prob(full, log_pi, lt, dm, ds, lo[:t], log_obs_final=fin,
                                    max_duration=ov.D)
            assert lp == pytest.approx(lp_ref, rel=1e-10, abs=1e-9)
            assert own == pytest.approx(lp_ref, rel=1e-10, abs=1e-9)  # ties may differ
            np.testing.assert_array_equal(full[t - 1:], s)
            assert full[start - 1] == s[0] and (start == 1 or full[start - 2] != s[0])
            n += 1
    assert n > 500


def test_online_viterbi_input_checks():
    ov = OnlineViterbi(np.log([0.5, 0.5]), np.log([[0.5, 0.5], [0.5, 0.5]]), [3, 3], [1, 1], 5)
    with pytest.raises(ValueError, match="observe"):
        ov.plan()
    with pytest.raises(ValueError, match="finite"):
        ov.observe([0.0, np.inf])
    for _ in range(4):
        ov.observe([0.0, -1.0])
    with pytest.raises(ValueError, match="beyond"):
        ov.observe([0.0, 0.0])


def test_critical_damping_inertia_is_modal():
    rng = np.random.default_rng(0)
    A = rng.normal(size=(6, 6))
    Lam = A @ A.T + 3 * np.eye(6)
    K = np.diag([400.0, 900.0, 3000.0, 40.0, 100.0, 300.0])
    for zeta in (1.0, 0.7):
        D = critical_damping_inertia(K, Lam, zeta)
        import scipy.linalg

        w, V = scipy.linalg.eigh(K, Lam)
        np.testing.assert_allclose(V.T @ D @ V, np.diag(2 * zeta * np.sqrt(w)), atol=1e-8)
    # unit mass: the paper's 2 sqrt(K)
    np.testing.assert_allclose(critical_damping_inertia(400 * np.eye(6), np.eye(6)),
                               40 * np.eye(6), atol=1e-10)


def test_critical_damping_inertia_equals_scipy_formula():
    import scipy.linalg

    rng = np.random.default_rng(3)
    for _ in range(20):
        A, B = rng.normal(size=(2, 6, 6))
        Lam = A @ A.T + 0.1 * np.eye(6)
        K = B @ B.T * 500.0 + 40.0 * np.eye(6)
        w, V = scipy.linalg.eigh(K, Lam)
        LV = Lam @ V
        ref = 2.0 * 0.8 * (LV * np.sqrt(w)) @ LV.T
        np.testing.assert_allclose(critical_damping_inertia(K, Lam, 0.8), 0.5 * (ref + ref.T),
                                   rtol=1e-9, atol=1e-9 * np.abs(ref).max())
    with pytest.raises(ValueError, match="same shape"):
        critical_damping_inertia(np.eye(6), np.eye(3))


def _random_pose(rng, scale=0.1):
    return R3S3.exp(np.r_[0.4, 0.0, 0.3, 1.0, 0.0, 0.0, 0.0], rng.normal(scale=scale, size=6))


def test_force_blend_kernel():
    """The anchor offset ``o`` of ``force_blend``: ``K_beta (o + (1-b) d_a + b d_b) =
    (1-b) K_a d_a + b K_b d_b`` with ``d_k = Log_y(mu_k)``, zero at beta = 0 and 1 and for equal
    stiffnesses; and the compiled logarithm equals R3S3.log."""
    rng = np.random.default_rng(4)
    for _ in range(30):
        y, mu_a, mu_b = (_random_pose(rng) for _ in range(3))
        A, B = rng.normal(size=(2, 6, 6))
        Ka, Kb = A @ A.T * 300 + 40 * np.eye(6), B @ B.T * 300 + 40 * np.eye(6)
        beta = float(rng.uniform())
        o, Kbeta, S = ex_mod._force_blend_kernel(y, mu_a, mu_b, Ka, Kb, beta)
        da, db = R3S3.log(y, mu_a), R3S3.log(y, mu_b)
        np.testing.assert_allclose(Kbeta, (1 - beta) * Ka + beta * Kb, rtol=1e-12)
        np.testing.assert_allclose(S @ Kbeta, np.eye(6), atol=1e-9)
        np.testing.assert_allclose(Kbeta @ (o + (1 - beta) * da + beta * db),
                                   (1 - beta) * Ka @ da + beta * Kb @ db, rtol=1e-9, atol=1e-9)
        for b in (0.0, 1.0):
            np.testing.assert_allclose(ex_mod._force_blend_kernel(y, mu_a, mu_b, Ka, Kb, b)[0],
                                       0.0, atol=1e-12)
        np.testing.assert_allclose(ex_mod._force_blend_kernel(y, mu_a, mu_b, Ka, Ka, beta)[0],
                                   0.0, atol=1e-12)
        # progress: the projection of Log_{y0}(ref) on Log_{y0}(y1), clipped to [0, 1]
        w = np.array([1.0] * 3 + [0.01] * 3)
        d, e = R3S3.log(mu_a, mu_b), R3S3.log(mu_a, y)
        want = np.clip((e @ (w * d)) / (d @ (w * d)), 0.0, 1.0)
        assert ex_mod._progress_kernel(mu_a, mu_b, y, w) == pytest.approx(want, abs=1e-12)


# ---------------------------------------------------------------------------------------------
# The executor on a stub world (no simulator): the robot goes where it is commanded
# ---------------------------------------------------------------------------------------------
class StubWorld:
    """A robot that reaches every commanded pose within one control step (or is blocked from
    ``freeze_at`` on, an unmeasured obstacle); no forces, no inertia model."""

    def __init__(self, start, dt=1e-3, freeze_at=None):
        self.dt = dt
        self.t = 0.0
        self.pose = np.array(start, dtype=float)
        self.twist = np.zeros(6)
        self.cmd = self.pose.copy()
        self.freeze_at = freeze_at
        self.gripper = []

    def observe(self):
        return SimpleNamespace(time=self.t, tcp_pose=self.pose.copy(), tcp_twist=self.twist.copy(),
                               wrench=np.zeros(6), q=np.zeros(7), gripper_width=0.0)

    def command(self, pose, twist=None, accel=None, K=None, D=None):
        self.cmd = np.array(pose, dtype=float)

    def set_gripper(self, width, force=70.0):
        self.gripper.append((self.t, width, force))

    def step(self, n=1):
        for _ in range(n):
            self.t += self.dt
            if self.freeze_at is not None and self.t >= self.freeze_at:
                self.twist[:] = 0.0
                continue
            self.twist = R3S3.log(self.pose, self.cmd) / self.dt
            self.pose = self.cmd.copy()


@pytest.fixture(scope="module")
def stub_skill():
    # the synthetic demonstrations have no spread relative to their goal frame, so there the
    # covariances are the regulariser itself and set how hard the LQT tracks; the TP-HSMM's
    # generic 1e-6 keeps these executor tests' scenes as they were written (a skill's default,
    # lfd.skill.SKILL_REG, is 100 times tighter in position, for real demonstrations' scatter)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return ForcefulSkill(("robot", "object"), 6, skill="synthetic",
                             reg=1e-6).fit(synthetic_demos())


def _perceive(demo):
    return lambda: {"robot": demo.parts["robot"][0], "object": demo.parts["object"][0]}


def path_deviation(ref, init, window: int = 50):
    """Per sample of ``ref`` (n, 7): the distance to the nearest point of ``init`` within
    ``window`` samples, and the time shift (samples) to it: consistency of the path, invariant
    to the re-timing that the Viterbi does."""
    dev = np.empty(len(ref))
    shift = np.empty(len(ref), dtype=int)
    for i in range(len(ref)):
        a, b = max(0, i - window), min(len(init), i + window + 1)
        p0, p1 = init[a:b - 1, :3], init[a + 1:b, :3]  # the path's segments
        seg = p1 - p0
        lam = np.clip(((ref[i, :3] - p0) * seg).sum(1) / np.maximum((seg * seg).sum(1), 1e-18),
                      0.0, 1.0)
        d = np.linalg.norm(p0 + lam[:, None] * seg - ref[i, :3], axis=1)
        j = int(np.argmin(d))
        dev[i], shift[i] = d[j], a + j - i
    return dev, shift


def test_replanned_reference_stays_close_to_the_initial_plan(stub_skill):
    demo = synthetic_demos(M=1, seed=11)[0]
    world = StubWorld(demo.parts["robot"][0])
    # the stub tracks every command exactly, as eq. 8 with feed-forward does, and its virtual
    # attractor is the reference exactly with the controller's own inversion of eq. 8
    cfg = ExecutionConfig(feedforward="always", observation="controller")
    ex = SkillExecutor(stub_skill, world, _perceive(demo), 1.5, cfg, inertia=None)
    tr = ex.run()
    n = len(tr.samples["time"])
    dev, shift = path_deviation(tr.samples["ref_pose"], tr.initial_pose)
    assert dev.max() < 2e-3, f"re-planned reference left the initial path by {dev.max():.4f} m"
    assert np.abs(shift).max() <= 40  # re-timed by the Viterbi by at most 0.4 s
    assert (tr.replans["d_y"] == 0).all()  # everything explained: no transition
    # the initial synthesis + one re-plan per 10 ms sample but the last (step T is the end)
    assert len(tr.replans["replan_ms"]) == n - 1
    # the gripper channel: open at the start, a grasp (squeeze below the learned opening) later
    widths = [w for _, w, _ in world.gripper]
    assert widths[0] == pytest.approx(0.06, abs=2e-3) and min(widths) < 0.03


def _capture_lqt(monkeypatch):
    calls = []
    orig = ex_mod.lqt_pose

    def spy(mu, prec, dt, **kw):
        res = orig(mu, prec, dt, **kw)
        calls.append({"mu": np.array(mu), "x0": np.array(kw["x0"]), "pose0": res.pose[0].copy()})
        return res

    monkeypatch.setattr(ex_mod, "lqt_pose", spy)
    return calls


def test_transition_starts_at_the_current_pose(stub_skill, monkeypatch):
    """Paper's transition (``transition_start="measured"``): when the robot is blocked by an
    unmeasured obstacle, the re-planned reference starts at the robot's pose and ramps to the
    via-point y_t (here the pose itself: no force is measured) within d_y steps."""
    demo = synthetic_demos(M=1, seed=12)[0]
    world = StubWorld(demo.parts["robot"][0], freeze_at=0.4)
    cfg = ExecutionConfig(transition_start="measured", transition_gate=1.0,
                          transition_persistence=1, transition_noise=(1e-4, 1e-3))
    calls = _capture_lqt(monkeypatch)
    ex = SkillExecutor(stub_skill, world, _perceive(demo), 1.0, cfg, inertia=None)
    tr = ex.run()
    d_y = tr.replans["d_y"].astype(int)
    assert (d_y > 0).any(), "the blocked robot should trigger a transition"
    frozen = world.pose
    obs = tr.samples["observation"]
    t_replan = tr.replans["replan_time"]
    for i, (c, dy) in enumerate(zip(calls, d_y, strict=True)):
        if dy > 0 and t_replan[i] > 0.41:  # after the arm got blocked
            # re-plan i (sample i): the LQT starts at the measured pose, which is the frozen one
            np.testing.assert_allclose(c["x0"], c["pose0"], atol=1e-12)
            np.testing.assert_allclose(c["x0"][:3], frozen[:3], atol=1e-12)
            # the transition component: a geodesic ramp from there to the via-point y_t
            np.testing.assert_allclose(c["mu"][dy - 1], obs[i], atol=1e-9)
            step = np.linalg.norm(np.diff(c["mu"][:dy, :3], axis=0), axis=1)
            assert dy == 1 or np.ptp(step) < 1e-9  # evenly spaced: the transition speed


def test_reference_mode_keeps_the_command_continuous(stub_skill, monkeypatch):
    """Default ``transition_start="reference"``: each re-plan starts at the current reference,
    so the commanded pose never jumps (the robot may be blocked, the command stays smooth)."""
    demo = synthetic_demos(M=1, seed=13)[0]
    world = StubWorld(demo.parts["robot"][0], freeze_at=0.4)
    cfg = ExecutionConfig(transition_gate=1.0, transition_persistence=1,
                          transition_noise=(1e-4, 1e-3))
    calls = _capture_lqt(monkeypatch)
    cmds = []
    orig = world.command

    def record(pose, *a, **k):
        cmds.append(np.array(pose))
        orig(pose, *a, **k)

    world.command = record
    SkillExecutor(stub_skill, world, _perceive(demo), 1.0, cfg, inertia=None).run()
    cmds = np.array(cmds)
    step = np.linalg.norm(np.diff(cmds[:, :3], axis=0), axis=1)
    assert step.max() < 1e-3  # < 1 m/s at 1 kHz
    for c in calls[1:]:
        np.testing.assert_allclose(c["x0"], c["pose0"], atol=1e-12)


def test_trace_round_trip(stub_skill, tmp_path):
    demo = synthetic_demos(M=1, seed=14)[0]
    tr = SkillExecutor(stub_skill, StubWorld(demo.parts["robot"][0]), _perceive(demo), 0.5,
                       inertia=None).run()
    tr.save(tmp_path / "trace.npz")
    back = ExecutionTrace.load(tmp_path / "trace.npz")
    for k, v in tr.samples.items():
        np.testing.assert_array_equal(back.samples[k], v)
    for k, v in tr.replans.items():
        np.testing.assert_array_equal(back.replans[k], v)
    np.testing.assert_array_equal(back.initial_pose, tr.initial_pose)
    assert back.meta["skill"] == "synthetic" and back.meta["config.replan_hz"] == 100.0
    st = tr.replan_stats()
    assert st["n"] == len(tr.replans["replan_ms"]) - 1 and st["median_ms"] > 0


def test_config_checks():
    with pytest.raises(ValueError, match="transition_start"):
        ExecutionConfig(transition_start="robot")
    with pytest.raises(ValueError, match="observation"):
        ExecutionConfig(observation="magic")
    with pytest.raises(ValueError, match="feedforward"):
        ExecutionConfig(feedforward="sometimes")
    with pytest.raises(ValueError, match="replan_hz"):
        ExecutionConfig(replan_hz=-1)
    with pytest.raises(ValueError, match="free_motion_band"):
        ExecutionConfig(free_motion_band=0.5)


def test_feedforward_gains_ramp_in_log_ratio():
    ratio, band = 2.0, 2.0
    force = np.ones(7)
    motion = np.array([0.5, 1.0, np.sqrt(2.0), 2.0, 2 * np.sqrt(2.0), 4.0, 8.0])
    g = feedforward_gains(motion, force, ratio, band)
    # 0 below ratio / band, 1 above ratio * band, linear in log(rho) between
    np.testing.assert_allclose(g, [0.0, 0.0, 0.25, 0.5, 0.75, 1.0, 1.0], atol=1e-12)
    # no wrench: free motion; no motion: contact (also both zero)
    np.testing.assert_array_equal(
        feedforward_gains([1.0, 0.0, 0.0], [0.0, 1.0, 0.0], ratio, band), [1.0, 0.0, 0.0])
    # band 1: the hard threshold [rho > ratio]
    np.testing.assert_array_equal(feedforward_gains(motion, force, ratio, 1.0),
                                  (motion > ratio * force).astype(float))
    with pytest.raises(ValueError, match="band"):
        feedforward_gains(motion, force, ratio, 0.9)


def test_feedforward_gain_is_continuous_at_the_threshold():
    """A component at the threshold (press_pcb's last descent onto the board): a few per cent
    of change in its motion/wrench ratio changes the gain by a few per cent, where the hard
    threshold jumps from 0 to 1."""
    below, above = feedforward_gains([1.93, 2.22], [1.0, 1.0])
    assert 0.0 < below < above < 1.0
    assert above - below < 0.15
    hard = feedforward_gains([1.93, 2.22], [1.0, 1.0], band=1.0)
    np.testing.assert_array_equal(hard, [0.0, 1.0])


def test_executor_uses_the_ramped_gains(stub_skill):
    """The executor's per-component feed-forward gains are :func:`feedforward_gains` of the
    skill's motion and wrench terms (``"free-motion"``), 1 (``"always"``), 0 (``"never"``)."""
    demo = synthetic_demos(M=1, seed=15)[0]
    for ff, expect in (("free-motion", feedforward_gains(stub_skill.motion_term,
                                                         stub_skill.force_term)),
                       ("always", np.ones(stub_skill.n_components)),
                       ("never", np.zeros(stub_skill.n_components))):
        ex = SkillExecutor(stub_skill, StubWorld(demo.parts["robot"][0]), _perceive(demo), 0.05,
                           ExecutionConfig(feedforward=ff), inertia=None)
        ex.run()
        np.testing.assert_array_equal(ex.state.model.ff, expect)


def test_replan_rate_must_divide_the_control_rate(stub_skill):
    demo = synthetic_demos(M=1, seed=15)[0]
    with pytest.raises(ValueError, match="replan_hz"):
        SkillExecutor(stub_skill, StubWorld(demo.parts["robot"][0]), _perceive(demo), 1.0,
                      ExecutionConfig(replan_hz=300.0), inertia=None)
    # every control step is allowed
    SkillExecutor(stub_skill, StubWorld(demo.parts["robot"][0]), _perceive(demo), 1.0,
                  ExecutionConfig(replan_hz=1000.0), inertia=None)


# ---------------------------------------------------------------------------------------------
# In the simulated workcell: insert_shaft learned from two teacher demonstrations
# ---------------------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def insert_skill():
    from lfd.sim.tasks import make
    from lfd.sim.teacher import demonstrate

    demos = [demonstrate(make("insert_shaft", 500 + i, plant="ideal"), 900 + i) for i in range(2)]
    assert all(d.meta["success"] for d in demos)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return ForcefulSkill.for_skill("insert_shaft").fit(demos)


def _run(skill, seed, disturbance=None):
    from lfd.sim.tasks import make

    # Alg. 1 on the controller's own model, as the paper's figures (lfd.paper.adaptation)
    task = make("insert_shaft", seed, plant="ideal")
    if disturbance is not None:
        task.world.pre_hooks.append(disturbance(task))
    tr = SkillExecutor(skill, task.world, task.frames, task.T,
                       ExecutionConfig(wrench_integral=0.0)).run()
    task.run()
    return task, tr


@pytest.mark.sim
def test_insert_shaft_succeeds_and_replanning_is_consistent(insert_skill):
    task, tr = _run(insert_skill, 2024)
    ok, reason, metrics = task.check()
    assert ok, (reason, metrics)
    # no disturbance: the re-planned reference stays on the initial synthesis' path (measured
    # ~0.5 mm), re-timed by the Viterbi by a few tenths of a second at most
    dev, shift = path_deviation(tr.samples["ref_pose"], tr.initial_pose)
    assert dev.max() < 2e-3 and np.abs(shift).max() * DT <= 0.5
    assert tr.replan_stats()["n"] >= 500 and tr.meta["lqt_convergence_warnings"] == 0


@pytest.mark.sim
@pytest.mark.parametrize("kind", ["push-x", "force-z"])
def test_fig7_disturbances_are_recovered(insert_skill, kind):
    """Paper Fig. 7: a push along x (on the tool, measured by the wrist sensor) during the
    approach, and a lifting force along z during the insertion: the execution recovers and the
    shaft clicks."""
    from lfd.sim.disturbances import ContactForce, Push

    if kind == "push-x":
        def make_push(task):
            return Push(force=25.0, t0=1.2, duration=0.6, axis="x")
        task, tr = _run(insert_skill, 77, make_push)
        t = tr.samples["time"]
        e = np.linalg.norm(tr.samples["pose"][:, :2] - tr.samples["ref_pose"][:, :2], axis=1)
        before = (t > 0.8) & (t < 1.15)
        during = (t > 1.35) & (t < 1.65)
        # the push ends at 1.8 s; the windows end where the shaft meets the gear (a lateral
        # force on the wrist, ~2.3-2.4 s, depending on how the Viterbi re-timed the approach)
        fxy = np.linalg.norm(tr.samples["wrench"][:, :2], axis=1)
        t_meet = min(2.3, t[(t > 1.85) & (fxy > 0.5)].min())
        after = (t > 1.85) & (t < t_meet)
        late = (t > t_meet - 0.1) & (t < t_meet)
        assert e[during].max() > 2e-3 + 2 * e[before].max()  # the push displaced the tool ...
        # ... and it comes back to the reference: the deviation decays (at the prior's ~1000 N/m
        # in the free directions, measured 1.8 mm 0.1 s after the release, 0.22 mm 0.5 s after)
        # to within 0.5 mm and to a fifth of the displacement before the shaft meets the gear
        ea = e[after]
        # it may grow again only up to the tracking error of the same approach without the push
        # (+0.1 mm): where the approach's feed-forward gain is ramped below 1
        # (lfd.execution.feedforward_gains) the tool lags its moving reference a little
        _, tr0 = _run(insert_skill, 77)
        t0 = tr0.samples["time"]
        e0 = np.linalg.norm(tr0.samples["pose"][:, :2] - tr0.samples["ref_pose"][:, :2], axis=1)
        undisturbed = np.interp(t[after], t0, e0)
        grows = np.diff(ea) >= 1e-5
        assert np.all(ea[1:][grows] < np.maximum(undisturbed[1:][grows], e[before].max()) + 1e-4), \
            "the deviation grows again after the push beyond the undisturbed tracking error"
        assert e[late].max() < min(5e-4, 0.2 * e[during].max())
    else:
        def make_lift(task):
            return ContactForce(force=15.0, duration=0.5, contact_threshold=5.0, delay=0.05)
        task, tr = _run(insert_skill, 78, make_lift)
    ok, reason, metrics = task.check()
    assert ok, (kind, reason, metrics)


@pytest.mark.sim
def test_press_pcb_force_blend_keeps_the_board_force_in_the_window():
    """press_pcb with the default skill (MAP stiffness prior): its stiff press onsets are
    followed by soft holds whose attractors lie deep under the board. With the force blend
    (default) the commanded spring force changes smoothly and the board force stays below the
    65 N damage limit (measured 41-46 N on three scenes; on this one the commanded z force
    changes by at most 5.4 N per 10 ms, the anchor is up to 34 mm off y*); switching the
    compliance at the component boundary instead (``force_blend=False``) gives 63-67 N and
    20 N steps (board_damaged here, a missed pin on one of the two other scenes)."""
    from lfd.eval.methods import learned_skill, run_skill_method
    from lfd.eval.trials import trial_seed
    from lfd.sim.tasks import make

    skill = learned_skill("press_pcb", "ours")
    task = make("press_pcb", trial_seed(0, 0))
    _, tr = run_skill_method("ours", task, skill=skill)
    ok, reason, metrics = task.check()
    assert ok, (reason, metrics)
    assert metrics["peak_force"] < 55.0
    s = tr.samples
    F = np.einsum("tij,tj->ti", s["stiffness"], R3S3.log(s["pose"], s["anchor_pose"]))
    assert np.abs(np.diff(F[:, 2])).max() < 12.0
    # the anchor differs from y* only by the blend's offset (centimetres at most)
    off = np.linalg.norm(s["anchor_pose"][:, :3] - s["ref_pose"][:, :3], axis=1)
    assert 1e-4 < off.max() < 0.08


def test_next_components_equals_a_loop():
    rng = np.random.default_rng(5)
    for n in (0, 1, 2, 7, 50):
        seq = np.repeat(rng.integers(0, 4, size=n), rng.integers(1, 4, size=n))
        want = np.full(len(seq), -1)
        for i in range(len(seq)):
            # the component after the first change at or after step i
            nxt = next((k for k in range(i, len(seq) - 1) if seq[k + 1] != seq[k]), None)
            want[i] = -1 if nxt is None else seq[nxt + 1]
        np.testing.assert_array_equal(ex_mod._next_components(seq), want)


# ---------------------------------------------------------------------------------------------
# The run state: the packed reference, a fresh state per run, the transition check (eq. 9)
# ---------------------------------------------------------------------------------------------
def test_reference_views_are_the_packed_buffer_the_kernel_fills():
    """``Reference.pose/twist/accel`` are views of ``packed``; ``_reference_at`` writes through
    them the closed form of a plan that holds the acceleration over the step."""
    rng = np.random.default_rng(6)
    H = 5
    pose = np.stack([_random_pose(rng) for _ in range(H)])
    vel, acc = rng.normal(size=(2, H, 6))
    ref = ex_mod.Reference(pose[0])
    np.testing.assert_array_equal(ref.pose, pose[0])
    np.testing.assert_array_equal(ref.packed[7:], 0.0)
    for view in (ref.pose, ref.twist, ref.accel):
        assert np.shares_memory(view, ref.packed)
    for i in range(H):
        h = float(rng.uniform(0.0, DT))
        ex_mod._reference_at(pose, vel, acc, i, h, ref.packed)
        np.testing.assert_allclose(ref.pose, R3S3.exp(pose[i], h * vel[i] + 0.5 * h * h * acc[i]),
                                   atol=1e-12)
        np.testing.assert_allclose(ref.twist, vel[i] + h * acc[i], rtol=1e-14, atol=1e-15)
        np.testing.assert_array_equal(ref.accel, acc[i])


def test_each_run_starts_from_a_fresh_state(stub_skill):
    """Two runs of one executor give the same trace: nothing of the first leaks into the
    second (the state is rebuilt by ``_start``)."""
    demo = synthetic_demos(M=1, seed=16)[0]
    start = demo.parts["robot"][0]
    ex = SkillExecutor(stub_skill, StubWorld(start), _perceive(demo), 0.5, inertia=None)
    a = ex.run()
    assert ex.state.trace is a and ex.state.plan is not None
    ex.world = StubWorld(start)
    b = ex.run()
    assert ex.state.trace is b and b is not a
    for k, v in a.samples.items():
        np.testing.assert_array_equal(b.samples[k], v)
    for k, v in a.replans.items():
        if k != "replan_ms":  # wall time
            np.testing.assert_array_equal(b.replans[k], v)


def test_transition_check_needs_persistent_evidence(stub_skill):
    """Eq. 9's trigger: ``d_y > 0`` only after ``transition_persistence`` consecutive samples
    outside the gate, then ``round(steps_per_m * distance)`` capped at ``max_transition``; one
    sample inside resets the count."""
    demo = synthetic_demos(M=1, seed=17)[0]
    cfg = ExecutionConfig(transition_persistence=3, max_transition=4.0)
    ex = SkillExecutor(stub_skill, StubWorld(demo.parts["robot"][0]), _perceive(demo), 0.5, cfg,
                       inertia=None)
    ex.run()
    st = ex.state
    z = st.gmm.means[0].copy()
    far = R3S3.exp(z, np.r_[0.15, 0.0, 0.0, 0.0, 0.0, 0.0])  # 15 cm: 300 steps at 5 cm/s
    very_far = R3S3.exp(z, np.r_[0.0, 0.0, 0.0, 0.0, 3.0, 0.0])  # 0.3 m-equivalent: 600 > 400
    st.outside = 0
    got = []
    for y in (far, far, far, far, z, far, very_far, very_far):
        st.y_last = y
        got.append(ex._transition_check(0, z))
    assert got == [0, 0, 300, 300, 0, 0, 0, 400]
