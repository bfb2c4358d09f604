"""Tests of lfd.paper.adaptation (paper Fig. 6 and Fig. 7): metrics on synthetic data,
disturbance bookkeeping, and the recording executor on a real insert_shaft execution."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

from lfd.paper import adaptation as A
from lfd.sim.disturbances import ContactForce, Push, UnsensedPush, make_disturbances
from lfd.skill import DT


# ---------------------------------------------------------------------------------------------
# Pure functions
# ---------------------------------------------------------------------------------------------
def test_deviation_metrics_recovery():
    t = DT * np.arange(400)
    ref = np.zeros((400, 7))
    pose = np.zeros((400, 7))
    # 5 mm bump between 1.0 and 1.5 s, back to 0.2 mm noise-free after 1.8 s
    bump = (t >= 1.0) & (t < 1.8)
    pose[bump, 0] = 5e-3 * np.sin(np.pi * (t[bump] - 1.0) / 0.8)
    m = A.deviation_metrics(t, pose, ref, (1.0, 1.5), "x")
    assert m["max_mm"] == pytest.approx(5.0, abs=0.01)
    assert m["t_max"] == pytest.approx(1.4, abs=0.011)
    assert m["threshold_mm"] == pytest.approx(1.0)  # the floor (no deviation before)
    # back below 1 mm once sin(pi (t - 1) / 0.8) < 0.2
    t_back = 1.0 + 0.8 * (1 - np.arcsin(0.2) / np.pi)
    assert m["recovered_at"] == pytest.approx(t_back, abs=0.011)
    assert m["recovery_s"] == pytest.approx(t_back - 1.5, abs=0.011)
    # along an undisturbed axis: nothing to recover from
    mz = A.deviation_metrics(t, pose, ref, (1.0, 1.5), "z")
    assert mz["max_mm"] == 0.0 and mz["recovered_at"] == pytest.approx(t[np.argmax(t >= 1.0)])
    assert np.isnan(A.deviation_metrics(t, pose, ref, None)["max_mm"])
    with pytest.raises(ValueError, match="axis"):
        A.deviation_metrics(t, pose, ref, (1.0, 1.5), "w")
    with pytest.raises(ValueError, match="window"):
        A.deviation_metrics(t, pose, ref, (1.5, 1.0), "x")


def test_deviation_never_recovers_is_nan():
    t = DT * np.arange(200)
    ref = np.zeros((200, 7))
    pose = np.zeros((200, 7))
    pose[t >= 1.0, 0] = 0.01
    m = A.deviation_metrics(t, pose, ref, (1.0, 1.2), "x")
    assert m["max_mm"] == pytest.approx(10.0) and np.isnan(m["recovered_at"])


def test_windows_attribution():
    t = DT * np.arange(300)
    applied = np.zeros((300, 3))
    push = Push(force=20.0, t0=0.5, duration=0.5, axis="x")
    lift = ContactForce(force=15.0, duration=0.5)
    on_p = (t > 0.5) & (t < 1.0)
    on_l = (t >= 2.0) & (t <= 2.5)
    applied[on_p, 0] = 10.0
    applied[on_l, 2] = 15.0
    w = A._windows(("push-x", "force-z"), [push, lift], t, applied)
    assert w["push-x"] == (pytest.approx(0.51), pytest.approx(0.99))
    assert w["force-z"] == (pytest.approx(2.0), pytest.approx(2.5))
    w = A._windows(("force-z",), [lift], t, np.zeros((300, 3)))
    assert w["force-z"] is None


def test_make_disturbances_names():
    class FakeTask:
        T = 5.0

    hooks = make_disturbances(["push-x", "force-z-push", "unsensed-push-x"], FakeTask())
    assert isinstance(hooks[0], Push) and hooks[0].t0 == pytest.approx(1.5)
    assert isinstance(hooks[1], ContactForce) and hooks[1].contact_threshold == 30.0
    assert isinstance(hooks[2], UnsensedPush) and hooks[2].force == A.FIG6_PUSH["force"]
    with pytest.raises(ValueError, match="unknown disturbance 'shake'"):
        make_disturbances(["shake"], FakeTask())
    with pytest.raises(TypeError):
        make_disturbances("push-x", FakeTask())
    with pytest.raises(ValueError, match="unknown method"):
        A.run_adaptation("insert_shaft", "magic")
    with pytest.raises(ValueError, match="unknown condition"):
        A.fig7_runs({"ours": ["earthquake"]})


def test_demo_push_force():
    from lfd.demo import load_demos
    from lfd.eval.methods import demo_root

    demos = load_demos(demo_root() / "insert_shaft")
    f = A.demo_push_force(demos)
    assert f.shape == (len(demos),) and np.all((f > 35.0) & (f < 80.0))  # above the click
    d = demos[0]
    d.stage = None
    with pytest.raises(ValueError, match="push"):
        A.demo_push_force([d])


def test_unsensed_push_is_not_measured():
    from lfd.sim.world import World

    w = World.empty()
    w.hold()
    p = UnsensedPush(force=20.0, t0=0.0, duration=0.2, axis="x")
    f = []
    for _ in range(150):
        p(w)
        w.step(1)
        f.append(w.observe().wrench[0])
    assert abs(p.force_at(0.1) - 20.0) < 1e-9
    assert np.max(np.abs(f)) < 2.0  # the sensor does not see the 20 N push above it


# ---------------------------------------------------------------------------------------------
# Real executions (insert_shaft)
# ---------------------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def skill():
    from lfd.eval.methods import learned_skill

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return learned_skill("insert_shaft", "ours")


@pytest.mark.sim
def test_recording_does_not_change_the_run(skill):
    from lfd.execution import ExecutionConfig, SkillExecutor
    from lfd.sim.tasks import make

    task = make("insert_shaft", 33, plant=A.ADAPTATION_PLANT)
    plain = SkillExecutor(skill, task.world, task.frames, task.T,
                          ExecutionConfig(**A.ADAPTATION_CONFIG)).run()
    rec = A.run_adaptation("insert_shaft", "ours", 33, (), snapshot_at=[1.0, 3.0],
                           skill_model=skill)
    for k in ("pose", "ref_pose", "component", "wrench"):
        np.testing.assert_array_equal(plain.samples[k], rec.trace.samples[k])
    assert [s.time for s in rec.snapshots] == [pytest.approx(1.0), pytest.approx(3.0)]
    s = rec.snapshots[1]
    assert s.d_y == 0 and len(s.sequence) == len(s.pose) == len(s.means)
    # the Viterbi's whole sequence ends with the plan from t on
    np.testing.assert_array_equal(s.full_sequence[-len(s.sequence):], s.sequence)
    assert len(s.full_sequence) == int(round(task.T / DT))
    np.testing.assert_allclose(s.means, rec.trace.global_means[s.sequence])
    i = int(round(s.time / DT))
    np.testing.assert_allclose(s.start, rec.trace.samples["ref_pose"][i], atol=1e-9)
    assert np.all(rec.applied == 0.0) and rec.windows == {}


@pytest.mark.sim
def test_fig6_transition_snapshot(skill):
    import matplotlib

    matplotlib.use("Agg")
    run = A.fig6_run(skill_model=skill)
    assert run.snapshots, "the push above the sensor must trigger a transition k_y"
    s = run.snapshots[0]
    assert s.d_y > 0 and s.time >= run.windows["unsensed-push-x"][0]
    # the transition's means ramp from the start of the LQT to the virtual attractor y_t
    np.testing.assert_allclose(s.means[s.d_y - 1], s.y, atol=1e-9)
    np.testing.assert_allclose(s.pose[0], s.start, atol=1e-12)
    np.testing.assert_array_equal(s.full_sequence[-(len(s.sequence) - s.d_y):],
                                  s.sequence[s.d_y:])
    assert np.all(s.sequence[:s.d_y] == s.sequence[s.d_y])  # k_y has s*_t's covariance
    num = A.fig6_numbers(run)
    assert num["transitions"] == int((run.trace.replans["d_y"] > 0).sum()) >= 1
    assert num["d_y"] == s.d_y and num["replan_median_ms"] > 0
    # the push above the sensor is not in the part force
    np.testing.assert_array_equal(run.sensed_applied, 0.0)
    assert np.abs(run.applied[:, 0]).max() > 20.0
    A.draw_fig6_scheme(run)
    A.draw_fig6_timeline(run)
    with pytest.raises(ValueError, match="no re-plan was kept"):
        A._first_snapshot(A.run_adaptation("insert_shaft", "ours", 33, (), transitions=False,
                                           skill_model=skill))


@pytest.mark.sim
def test_fig7_push_run_and_table(skill):
    import matplotlib

    from lfd.demo import load_demos
    from lfd.eval.methods import demo_root

    matplotlib.use("Agg")
    none = A.run_adaptation("insert_shaft", "ours", 34, (), skill_model=skill)
    push = A.run_adaptation("insert_shaft", "ours", 34, ("push-x",), skill_model=skill)
    a, b = push.windows["push-x"]
    assert a == pytest.approx(0.3 * 5.7, abs=0.02) and b - a == pytest.approx(0.5, abs=0.03)
    on = (push.time >= a) & (push.time <= b)
    assert push.applied[on, 0].max() == pytest.approx(20.0, rel=0.02)
    np.testing.assert_allclose(push.part_force,
                               push.trace.samples["wrench"][:, :3] - push.sensed_applied)
    demos = load_demos(demo_root() / "insert_shaft")
    tab = A.fig7_table({("ours", "none"): none, ("ours", "push-x"): push}, demos)
    row = tab.loc[("ours", "push-x")]
    assert row["max |x - y*| along x [mm]"] > 1.0 and np.isfinite(row["recovery [s]"])
    assert row["y* moved [mm]"] < 2.0  # the measured push does not move the reference
    assert bool(row["success"]) == push.success
    A.draw_fig7(push, A.demo_push_force(demos), baseline=none)
