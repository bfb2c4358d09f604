"""Task scenes, their physics and the oracle (fast: a few seconds of simulation per test)."""

from __future__ import annotations

import numpy as np
import pytest

from lfd.sim import oracle
from lfd.sim.disturbances import ContactForce, Push
from lfd.sim.tasks import SKILLS, make
from lfd.sim.tasks import params as P

pytestmark = pytest.mark.sim


def _min_contact_dist(task) -> list[float]:
    out = [0.0]

    def hook(world):
        d = world.data
        if d.ncon:
            out[0] = min(out[0], float(d.contact.dist[: d.ncon].min()))

    task.world.post_hooks.append(hook)
    return out


def test_skill_list():
    assert SKILLS == ["grasp_gear", "mount_gear", "pick_shaft", "insert_shaft", "pick_peg",
                      "slide_peg", "press_pcb"]
    with pytest.raises(ValueError, match="unknown skill"):
        make("fly", 0)


@pytest.mark.parametrize("skill", SKILLS)
def test_scene_builds_and_rests(skill):
    task = make(skill, 3)
    poses0 = task.part_poses()
    pen = _min_contact_dist(task)
    task.run(0.3)
    d = task.data
    assert np.isfinite(d.qpos).all() and np.isfinite(d.qvel).all()
    for name, p in task.part_poses().items():
        assert np.linalg.norm(p[:3] - poses0[name][:3]) < 1e-3, name  # nothing falls or drifts
    assert pen[0] > -1e-3  # no interpenetration
    ok, reason, metrics = task.check()
    assert not ok and reason != "success"
    assert set(task.frames()) >= set(task.frame_names)
    assert task.T == P.DURATION[skill]
    assert task.info["seed"] == 3 and "friction" in task.info


def test_randomisation_is_seeded():
    a, b, c = make("insert_shaft", 5), make("insert_shaft", 5), make("insert_shaft", 6)
    assert a.info == b.info
    assert a.info != c.info
    np.testing.assert_array_equal(a.q0, b.q0)


def _insert_to_plunger(task):
    segs = oracle.plan(task)
    oracle.execute(task, segs[:3])  # approach, through the gear, wiggle into the hole


@pytest.mark.parametrize("force, clicked", [(15.0, False), (55.0, True)])
def test_shaft_click_needs_a_large_force(force, clicked):
    task = make("insert_shaft", 1)
    _insert_to_plunger(task)
    K = np.array([1500, 1500, 3000, 100, 100, 100.0])
    tip = task.plunger_top_rest() - [0, 0, P.SHAFT_CLICK_TRAVEL + force / K[2]]
    oracle.execute(task, [oracle.Segment(1.0, task.tcp_for_tip(tip), K),
                          oracle.Segment(0.5, task.tcp_for_tip(tip), K)])
    ok, reason, m = task.check()
    assert ok == clicked, (reason, m)
    if not clicked:
        assert reason == "no_click" and m["plunger_travel_mm"] < 0.5


def test_pcb_force_window():
    weak = make("press_pcb", 2)
    oracle.run_oracle(weak, force=8.0)
    weak.run()
    assert weak.check()[1] == "pins_not_seated"
    hard = make("press_pcb", 2)
    oracle.run_oracle(hard, force=120.0)
    hard.run()
    ok, reason, m = hard.check()
    assert reason == "board_damaged" and m["peak_force"] > P.PCB_DAMAGE_FORCE


def test_pcb_missed_site():
    task = make("press_pcb", 4)
    segs = oracle.plan(task)
    off = np.array([0.0, 0.004, 0.0])  # every pose 4 mm off the press sites
    for s in segs:
        s.pose = s.pose.copy()
        s.pose[:3] += off
    oracle.execute(task, segs)
    task.run()
    ok, reason, m = task.check()
    assert reason == "missed_pin", m


def test_peg_teeth_must_be_aligned():
    task = make("slide_peg", 0)
    _, ang = task.peg_local()
    assert abs(ang) > P.PEG_TEETH_TOL  # the trial starts misaligned
    oracle.run_oracle(task, twist=False)
    task.run()
    assert task.check()[1] == "teeth_not_aligned"


def test_peg_object_frame_does_not_carry_the_teeth_angle():
    """Two scenes whose teeth differ: the object frame, seen from the fixture, is the same (the
    shaft's top with the fixture's orientation); only the scene's truth (teeth_pose) differs."""
    from lfd.manifolds import pose_inv, pose_mul

    a, b = make("slide_peg", 0), make("slide_peg", 1)
    assert abs(a.teeth_angle - b.teeth_angle) > np.deg2rad(10.0)
    rel = [pose_mul(pose_inv(t.fixture_pose), t.true_frames()["object"]) for t in (a, b)]
    np.testing.assert_allclose(rel[0], rel[1], atol=1e-12)
    np.testing.assert_allclose(rel[0][3:], [1.0, 0.0, 0.0, 0.0], atol=1e-12)
    # same fixture pose, other teeth: the frame is unchanged (the rebuilt scene of seed 1 with
    # seed 0's fixture pose and teeth moved by 20 deg)
    b.fixture_pose = a.fixture_pose.copy()
    before = b.true_frames()["object"]
    b.teeth_angle = a.teeth_angle + np.deg2rad(20.0)
    np.testing.assert_array_equal(b.true_frames()["object"], before)
    np.testing.assert_array_equal(before, a.true_frames()["object"])
    assert not np.allclose(b.teeth_pose(), a.teeth_pose())


def _peg_push(task, k_rot_z: float):
    """Slide the peg down to just above the ribs at its start angle, then push lightly (10 N
    at the rib flanks) with the rotational stiffness ``k_rot_z`` about the vertical."""
    from lfd.manifolds import tangent_diagonal
    from lfd.sim.tasks.slide_peg import RIB_TOP, SHAFT_TOP

    yaw0 = task.peg_local_yaw()
    pt = lambda z: task.tcp_for_peg(task.peg_target(z, yaw0))  # noqa: E731
    K = tangent_diagonal([300, 300, 600], 40)
    Kp = np.array([300, 300, 1000, 40, 40, k_rot_z])
    Dp = 2 * np.sqrt(Kp)
    Dp[5] = min(Dp[5], 0.01)  # about the axis only the wrist's own joint damping slows it
    flank = RIB_TOP - 0.5 * (P.PEG_RIB_ROOF + P.PEG_KEY_ROOF)
    oracle.execute(task, [
        oracle.Segment(0.9, pt(SHAFT_TOP + 0.006), oracle.FREE, "approach"),
        oracle.Segment(0.6, pt(SHAFT_TOP - 0.006), K, "attach"),
        oracle.Segment(0.9, pt(RIB_TOP + 0.002), K, "slide"),
        oracle.Segment(0.3, pt(flank - 10.0 / Kp[2]), Kp, "push", D=Dp),
        oracle.Segment(2.2, pt(flank - 10.0 / Kp[2]), Kp, "push", D=Dp),
    ])
    pos, ang = task.peg_local()
    return pos[2], ang  # the peg's bottom (key tips) in the fixture frame, its angle to a gap


def test_peg_chamfers_turn_a_compliant_peg_into_the_gap():
    """The chamfered rib tops and key bottoms turn a peg that is free to rotate into the nearest
    gap under a light push; at the default 40 Nm/rad it stands on the flanks."""
    from lfd.sim.tasks.slide_peg import RIB_TOP

    soft = make("slide_peg", 1, plant="ideal")
    _, ang0 = soft.peg_local()
    assert abs(ang0) > 2 * P.PEG_TEETH_TOL  # starts well off the gaps
    z, ang = _peg_push(soft, 0.02)
    assert abs(ang) < P.PEG_TEETH_TOL
    assert z < RIB_TOP - P.PEG_ENGAGED_BELOW  # the keys went past the roofs, between the ribs
    stiff = make("slide_peg", 1)
    z, ang = _peg_push(stiff, 40.0)
    assert abs(ang - ang0) < np.deg2rad(3.0)  # held at the commanded angle
    assert z > RIB_TOP - P.PEG_ENGAGED_BELOW
    stiff.run()
    assert stiff.check()[1] == "teeth_not_aligned"


def test_gear_needs_a_push():
    task = make("mount_gear", 0)
    oracle.run_oracle(task, force=0.5)
    task.run()
    assert task.check()[1] == "not_seated"


@pytest.mark.parametrize("skill", SKILLS)
def test_oracle_succeeds(skill):
    task = make(skill, 11, plant="ideal")  # the scene's physics, on the controller's own model
    pen = _min_contact_dist(task)
    oracle.run_oracle(task)
    task.run()
    ok, reason, metrics = task.check()
    assert ok, (reason, metrics)
    assert pen[0] > -2e-3


@pytest.mark.parametrize("skill, reason", [("insert_shaft", "no_click"),
                                           ("press_pcb", "pins_not_seated")])
def test_pose_oracle_fails_for_the_physical_reason(skill, reason):
    from lfd.eval.trials import run_trial

    r = run_trial(skill, "pose-oracle", 11)
    assert not r["success"] and r["reason"] == reason, r["metrics"]


def test_disturbance_limits_and_profile():
    p = Push(force=20.0, t0=0.5, duration=0.4, axis="x")
    assert p.force_at(0.4) == 0.0 and abs(p.force_at(0.7) - 20.0) < 1e-9
    with pytest.raises(ValueError):
        Push(force=P.PUSH_MAX_FORCE + 1, t0=0, duration=0.1)
    with pytest.raises(ValueError):
        ContactForce(force=-(P.CONTACT_DISTURBANCE_MAX + 1))


def test_push_moves_the_robot_and_is_sensed():
    task = make("insert_shaft", 0)
    x0 = task.world.observe().tcp_pose[0]
    task.world.pre_hooks.append(Push(force=20.0, t0=0.0, duration=0.4, axis="x"))
    task.run(0.2)
    o = task.world.observe()
    assert o.tcp_pose[0] - x0 > 0.005  # pushed along +x against K = 400 N/m
    assert o.wrench[0] > 10.0  # the wrist sensor measures the push


def test_evaluate_csv(tmp_path):
    import pandas as pd

    from lfd.eval.trials import run_trials, trial_seed

    assert trial_seed(0, 1) == trial_seed(0, 1) != trial_seed(0, 2)
    out = tmp_path / "e.csv"
    df, recs = run_trials(["pick_shaft"], ["oracle"], 1, seed=7, out_csv=str(out), plant="ideal",
                          progress=False)
    back = pd.read_csv(out)
    assert list(back.columns[:5]) == ["skill", "method", "trials", "successes", "rate"]
    assert back.loc[0, "successes"] == 1 and back.loc[0, "seed"] == 7
    assert recs[0]["info"]["seed"] == trial_seed(7, 0)
    # the perception level and the mean error of the perceived frames (calibrated by default)
    assert back.loc[0, "perception"] == "calibrated"
    task = make("pick_shaft", trial_seed(7, 0))
    s = task.perception_summary()
    assert back.loc[0, "perception_pos_mm"] == pytest.approx(s["perception_pos_mm"], abs=1e-4)
    assert back.loc[0, "perception_yaw_deg"] == pytest.approx(s["perception_yaw_deg"], abs=1e-4)
    assert 0 < back.loc[0, "perception_pos_mm"] < 2.0
    trials_csv = pd.read_csv(tmp_path / "e.trials.csv")
    assert trials_csv.loc[0, "perception"] == "calibrated"


def test_render_still():
    # the book renders its figures offscreen, so a missing renderer (EGL) is a failure here
    from lfd.sim import render

    task = make("press_pcb", 0)
    img = render.still(task.world, "closeup", 160, 120)
    assert img.shape == (120, 160, 3) and img.std() > 1.0
