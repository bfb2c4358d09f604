"""Baselines of paper Sec. VI-C (lfd.eval.baselines): manual programs, demo-replay, traces."""

from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np
import pandas as pd
import pytest

from lfd.demo import Demo
from lfd.eval import baselines as B
from lfd.eval import trials
from lfd.manifolds import pose_inv, pose_mul, quat_conj, quat_log, quat_mul
from lfd.paper import tables
from lfd.sim.tasks import make
from lfd.sim.tasks import params as P
from lfd.sim.tasks.common import pose_from, quat_yaw, tcp_down

pytestmark = pytest.mark.sim


def _has_demos(skill: str) -> bool:
    d = B.demo_root() / skill
    return d.is_dir() and any(d.glob("demo_*.npz"))


def _waypoints():
    K = np.diag([500.0] * 3 + [40.0] * 3)
    return [
        B.Waypoint(tcp_down([0.50, 0.02, 0.20], 0.1), 0.30, K, "a"),
        B.Waypoint(tcp_down([0.52, -0.01, 0.15], -0.2), 0.25, 2 * K, "b"),
        B.Waypoint(tcp_down([0.52, -0.01, 0.10], -0.2), 0.40, 3 * K, "c"),
    ]


# ------------------------------------------------------------------------------------------
# Linear interpolation of the manual programs
# ------------------------------------------------------------------------------------------
def test_linear_reference_is_piecewise_linear():
    dt = 1e-3
    start = tcp_down([0.45, 0.0, 0.25], 0.0)
    wps = _waypoints()
    ref = B.linear_reference(start, wps, dt, hold=0.1)
    pos, seg = ref["pose"][:, :3], ref["segment"]
    full = np.vstack([start[:3], pos])
    d2 = full[2:] - 2 * full[1:-1] + full[:-2]  # second difference at sample i + 1 of `full`
    # seg_full[k] = segment of full[k]; full[0] is the start (segment 0)
    seg_full = np.concatenate([[0], seg])
    inside = (seg_full[:-2] == seg_full[1:-1]) & (seg_full[1:-1] == seg_full[2:])
    assert np.abs(d2[inside]).max() < 1e-12  # straight lines at constant speed
    corners = ~inside
    assert np.abs(d2[corners]).max() > 1e-5  # velocity steps at the waypoints: harsh corners
    # orientation: constant angular increment (geodesic at constant rate) inside segments
    q = np.vstack([start[3:], ref["pose"][:, 3:]])
    w = quat_log(quat_mul(q[1:], quat_conj(q[:-1])))
    seg_w = seg
    for j in range(len(wps)):
        wj = w[seg_w == j]
        assert np.abs(wj - wj[0]).max() < 1e-9
    # the waypoints are reached exactly at the segment ends, the twist is the segment's slope
    ends = np.flatnonzero(np.diff(seg)).tolist() + [len(seg) - 1]
    for j, wp in enumerate(wps):
        np.testing.assert_allclose(ref["pose"][ends[j], :3], wp.pose[:3], atol=1e-12)
        vj = ref["twist"][seg == j]
        np.testing.assert_allclose(vj[:, :3] * dt, np.diff(full, axis=0)[seg == j], atol=1e-12)
        np.testing.assert_array_equal(ref["K"][seg == j][0], wp.K)
    # hold: zero twist at the last waypoint
    assert np.all(ref["twist"][seg == len(wps)] == 0)
    assert (seg == len(wps)).sum() == 100


def test_linear_reference_rejects_bad_input():
    with pytest.raises(ValueError, match="no waypoints"):
        B.linear_reference(tcp_down([0.5, 0, 0.2]), [], 1e-3)
    bad = B.Waypoint(tcp_down([0.5, 0, 0.2]), 0.0, np.eye(6), "x")
    with pytest.raises(ValueError, match="duration"):
        B.linear_reference(tcp_down([0.5, 0, 0.2]), [bad], 1e-3)


# ------------------------------------------------------------------------------------------
# Manual programs in the simulated workcell
# ------------------------------------------------------------------------------------------
@pytest.mark.parametrize("skill,seed", [("insert_shaft", 11), ("insert_shaft", 12),
                                        ("slide_peg", 11), ("slide_peg", 12)])
def test_manual_succeeds(skill, seed):
    r = trials.run_trial(skill, "manual", seed, plant="ideal")  # the program, not the robot
    assert r["success"], (r["reason"], r["metrics"])
    assert r["method_out"]["stages"][-1] == "push"


def test_manual_program_uses_nominal_geometry_not_true_grasp():
    """Waypoints depend on the perceived frames and nominal dimensions only: two trials with
    the same fixture pose but different grasp jitter get the same program."""
    t = make("insert_shaft", 5, perception="exact")
    prog = B.manual_program(t)
    # moving the perceived frame moves every waypoint rigidly
    shift = pose_from([0.003, -0.002, 0.0], quat=quat_yaw(0.02))
    frames = t.frames()
    moved = SimpleNamespace(name="insert_shaft", frames=lambda: {
        **frames, "global": pose_mul(shift, frames["global"])})
    prog2 = B.manual_program(moved)
    for a, b in zip(prog.waypoints, prog2.waypoints):
        rel = pose_mul(a.pose, pose_inv(pose_mul(pose_inv(shift), b.pose)))
        assert np.linalg.norm(rel[:3]) < 1e-12
        assert np.linalg.norm(quat_log(rel[3:])) < 1e-12
    # the push target lies beyond the contact by F / K along the hole axis
    tip_depth = prog.params["tip_depth_below_tcp_m"]
    z_tip = prog.waypoints[-1].pose[2] - tip_depth
    z_plunger = P.CASING_TOP - P.HOLE_DEPTH
    assert z_tip == pytest.approx(z_plunger - P.SHAFT_CLICK_TRAVEL
                                  - B.MANUAL_FORCE["insert_shaft"] / 3000.0, abs=1e-12)


@pytest.mark.parametrize("skill", ["press_pcb", "mount_gear", "pick_peg"])
def test_manual_refuses_other_skills(skill):
    with pytest.raises(B.NotApplicable, match=f"no hand-programmed skill for '{skill}'"):
        B.manual_program(SimpleNamespace(name=skill))
    r = trials.run_trial(skill, "manual", 0)
    assert r["applicable"] is False and r["reason"] == "n/a" and not r["success"]
    assert r["build_s"] == 0.0  # no scene was built


def test_evaluate_reports_na():
    df, recs = tables.run_trials(["mount_gear"], ["manual"], 2, seed=0, progress=False)
    row = df.iloc[0]
    assert row["failures"] == "N/A" and math.isnan(row["rate"]) and row["successes"] is pd.NA
    assert all(not r["applicable"] for r in recs)


# ------------------------------------------------------------------------------------------
# Demo-replay
# ------------------------------------------------------------------------------------------
def _synthetic_demo(frame_pose):
    t = np.arange(5) * 0.01
    pose = np.array([tcp_down([0.5 + 0.01 * i, 0.0, 0.2], 0.05 * i) for i in range(5)])
    twist = np.tile([1.0, 0.0, 0.0, 0.0, 0.0, 5.0], (5, 1))
    return Demo(t, pose, twist, np.zeros((5, 6)), np.zeros((5, 6)),
                parts={"global": np.tile(frame_pose, (5, 1))}, meta={"skill": "insert_shaft"})


def test_retarget_keeps_poses_relative_to_the_frame():
    F_d = pose_from([0.55, 0.01, 0.0], quat=quat_yaw(0.03))
    F_t = pose_from([0.552, -0.003, 0.0], quat=quat_yaw(-0.04))
    demo = _synthetic_demo(F_d)
    pose, twist = B.retarget(demo, "global", F_t)
    for x_d, x_t in zip(demo.pose, pose):
        a = pose_mul(pose_inv(F_d), x_d)
        b = pose_mul(pose_inv(F_t), x_t)
        np.testing.assert_allclose(a[:3], b[:3], atol=1e-12)
        assert np.linalg.norm(quat_log(quat_mul(a[3:], quat_conj(b[3:])))) < 1e-12
    c, s = math.cos(-0.07), math.sin(-0.07)
    np.testing.assert_allclose(twist[0], [c, s, 0, 0, 0, 5.0], atol=1e-12)
    same, _ = B.retarget(demo, "global", F_d)
    np.testing.assert_allclose(same, demo.pose, atol=1e-12)
    with pytest.raises(ValueError, match="no recorded frame 'object'"):
        B.retarget(demo, "object", F_t)


def test_gripper_events_from_recorded_opening():
    t = np.arange(100) * 0.01
    w = np.full(100, 0.08)
    w[20:30] = np.linspace(0.08, 0.03, 10)  # closing on a 3 cm part
    w[30:70] = 0.03
    w[70:80] = np.linspace(0.03, 0.07, 10)  # release
    w[80:] = 0.07
    ev = B.gripper_events(t, w)
    assert len(ev) == 2
    assert ev[0][0] == pytest.approx(0.20) and ev[0][1] == 0.0  # grasp: close with force
    assert ev[1][0] == pytest.approx(0.70) and ev[1][1] == pytest.approx(0.07)
    assert B.gripper_events(t, np.full(100, 0.016)) == []  # part held throughout


def test_select_demo_is_seeded():
    picks = [B.select_demo(3, s) for s in range(60)]
    assert picks == [B.select_demo(3, s) for s in range(60)]
    assert set(picks) == {0, 1, 2}
    with pytest.raises(ValueError):
        B.select_demo(0, 1)


def test_lead_in_duration():
    x = tcp_down([0.5, 0.0, 0.2])
    assert B.lead_in_duration(x, x) == 0.0
    far = tcp_down([0.52, 0.0, 0.2])
    assert B.lead_in_duration(x, far) == pytest.approx(0.4)
    assert B.lead_in_duration(x, tcp_down([0.5, 0.0, 0.2], 1.5)) == 1.5


@pytest.mark.skipif(not _has_demos("insert_shaft"), reason="no insert_shaft demonstrations")
def test_replay_insert_shaft_fails_for_the_physical_reason():
    """The replayed poses reach the plunger but the default stiffness does not push through
    the click's breakaway: the shaft is inserted, the click is not."""
    r = trials.run_trial("insert_shaft", "replay", 11)
    out = r["method_out"]
    assert out["demo_file"].startswith("demo_") and out["stiffness"][0] == 400.0
    assert not r["success"] and r["reason"] == "no_click", r["metrics"]
    assert r["metrics"]["tip_above_plunger_mm"] < P.SHAFT_DEPTH_TOL * 1e3  # inserted
    assert r["metrics"]["plunger_travel_mm"] < P.SHAFT_CLICK_DONE * 1e3


@pytest.mark.skipif(not _has_demos("press_pcb"), reason="no press_pcb demonstrations")
def test_replay_press_pcb_runs_and_names_the_failure():
    r = trials.run_trial("press_pcb", "replay", 11)
    if not r["success"]:
        assert r["reason"] in ("pins_not_seated", "missed_pin", "board_damaged")
    assert r["method_out"]["frame"] == "global"


def test_replay_without_demos_is_a_clear_error(tmp_path, monkeypatch):
    monkeypatch.setenv(B.DEMO_ROOT_ENV, str(tmp_path))
    with pytest.raises(FileNotFoundError, match="no demonstrations of 'slide_peg'"):
        B.load_skill_demos("slide_peg")


# ------------------------------------------------------------------------------------------
# Traces (Fig. 8)
# ------------------------------------------------------------------------------------------
def test_record_trace_matches_the_evaluated_trial():
    seed = 21
    tr = B.record_trace("insert_shaft", "manual", seed)
    r = trials.run_trial("insert_shaft", "manual", seed)
    assert tr.success == r["success"] and tr.reason == r["reason"]
    assert tr.metrics == r["metrics"]  # recording does not perturb the trial (determinism)
    n = int(round((P.DURATION["insert_shaft"] + P.SETTLE) * 100)) + 1
    assert len(tr.t) == n and tr.pose.shape == (n, 7) and tr.target.shape == (n, 7)
    np.testing.assert_allclose(np.diff(tr.t), 0.01, atol=1e-9)
    yz = tr.plane("yz")
    assert yz.shape == (n, 2)
    # in the casing frame: the TCP ends on the hole axis, the shaft's length above the
    # clicked plunger (tip ~3 mm below the plunger's rest position)
    local = tr.plane("xz", frame=make("insert_shaft", seed).frames()["global"])
    depth = tr.method_out["tip_depth_below_tcp_m"]
    assert abs(local[-1, 0]) < 1e-3
    z_tip = local[-1, 1] - depth
    assert z_tip == pytest.approx(P.CASING_TOP - P.HOLE_DEPTH - P.SHAFT_CLICK_TRAVEL, abs=1e-3)
