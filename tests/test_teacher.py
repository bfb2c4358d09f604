"""The simulated kinesthetic teacher (lfd.sim.teacher) and the demonstration dataset.

Fast checks run one short demonstration (grasp_gear, ~1 s of simulation); the dataset checks read
``data/demos`` (regenerate with ``lfd demos all``; they are skipped if it is absent).
"""

from __future__ import annotations

import ast
import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from scipy import signal

from lfd.cli.data import demos_main
from lfd.demo import load_demos
from lfd.manifolds import quat_conj, quat_log, quat_mul
from lfd.sim.datasets import (
    MANIFEST_NAME,
    TABLE_I_M,
    content_digest,
    derive_seed,
    generate_demos,
    verify_manifest,
)

pytestmark = pytest.mark.sim

REPO = Path(__file__).resolve().parents[1]
DATA = REPO / "data" / "demos"  # the dataset committed with the repository
LEARNING = ("lfd.tphsmm", "lfd.attractor", "lfd.stiffness", "lfd.viterbi", "lfd.lqt",
            "lfd.gaussians", "lfd.skill", "lfd.execution", "lfd.eval.baselines", "lfd.synthetic",
            "lfd.frames")

needs_data = pytest.mark.skipif(not (DATA / MANIFEST_NAME).exists(),
                                reason="data/demos not generated (run `lfd demos all`)")


@pytest.fixture(scope="module")
def short_demo():
    from lfd.sim.tasks import make
    from lfd.sim.teacher import demonstrate

    return demonstrate(make("grasp_gear", 11, plant="ideal"), 5)


def _band(v: np.ndarray, fs: float = 100.0) -> tuple[float, float, float]:
    """Mean PSD of the high-passed velocity (m^2/s^2/Hz, summed over x, y, z) in the tremor band
    8-12 Hz, and its ratios to the 15-30 Hz and 4-6 Hz bands."""
    smooth = signal.savgol_filter(v, 31, 3, axis=0)
    f, P = signal.welch(v - smooth, fs=fs, nperseg=min(128, len(v)), axis=0)
    P = P.sum(axis=1)
    band = P[(f >= 8) & (f <= 12)].mean()
    return band, band / P[(f >= 15) & (f <= 30)].mean(), band / P[(f >= 4) & (f <= 6)].mean()


# --------------------------------------------------------------------------------------------
# The teacher knows nothing of learning
# --------------------------------------------------------------------------------------------
def test_teacher_imports_no_learning_code():
    code = ("import sys, lfd.sim.teacher, lfd.sim.datasets; "
            "print(' '.join(m for m in sys.modules if m.startswith('lfd')))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True, cwd=REPO).stdout.split()
    assert "lfd.sim.teacher" in out
    bad = [m for m in out if m.startswith(LEARNING)]
    assert not bad, f"the teacher pulls in learning code: {bad}"
    src = (REPO / "lfd/sim/teacher.py").read_text()
    for node in ast.walk(ast.parse(src)):
        if isinstance(node, ast.ImportFrom | ast.Import):
            names = [node.module] if isinstance(node, ast.ImportFrom) else \
                [a.name for a in node.names]
            for n in names:
                assert not (n or "").startswith(LEARNING), n


# --------------------------------------------------------------------------------------------
# One short demonstration
# --------------------------------------------------------------------------------------------
def test_short_demo_is_a_complete_multimodal_recording(short_demo):
    d = short_demo
    from lfd.sim.tasks import params as P
    from lfd.sim.teacher import STAGE_NAMES

    assert d.meta["success"] and d.meta["check"]["reason"] == "success"
    np.testing.assert_allclose(np.diff(d.t), 0.01, atol=1e-12)
    T = P.DURATION["grasp_gear"]
    assert abs(d.meta["duration"] - T) <= 0.05 * T + 0.02
    assert d.T == round(d.meta["duration"] * 100) + 1
    assert d.meta["stage_names"] == list(STAGE_NAMES["grasp_gear"])
    # stages in order, each present
    assert np.all(np.diff(d.stage) >= 0) and set(d.stage) == {0, 1, 2}
    assert {"robot", "object", "global", "gear"} <= set(d.parts)
    assert d.meta["frames"] == ["robot", "object"]
    # the robot frame is the start pose; the gear is lifted at the end
    np.testing.assert_allclose(d.parts["robot"][0, :3], d.pose[0, :3], atol=1e-9)
    assert d.parts["gear"][-1, 2] - d.parts["gear"][0, 2] > P.LIFT_MIN
    # the gripper closed on the hub
    assert d.gripper[0] > 0.05 and abs(d.gripper[-1] - 2 * P.GEAR_HUB_RADIUS) < 0.004
    for k in ("hand_pose", "hand_wrench", "hand_stiffness"):
        assert d.extras[k].shape[0] == d.T


def test_hand_stiffness_matches_the_stage_table(short_demo):
    from lfd.sim.teacher import HAND_STIFFNESS

    d = short_demo
    stages = d.meta["teacher"]["stages"]
    K = d.extras["hand_stiffness"]
    for s in stages:
        Kt, Kr = np.array(s["K_trans"]), np.array(s["K_rot"])
        # R diag(k) R^T: the eigenvalues are the table's values
        np.testing.assert_allclose(np.linalg.eigvalsh(Kt),
                                   sorted(HAND_STIFFNESS["grasp_gear"][s["name"]].k_trans))
        np.testing.assert_allclose(np.linalg.eigvalsh(Kr),
                                   sorted(HAND_STIFFNESS["grasp_gear"][s["name"]].k_rot))
        # away from the 0.1 s ramp at its start, the recorded K(t) is the stage's value
        rows = np.flatnonzero((d.stage == s["index"]) & (d.t >= s["t_start"] + 0.1))
        np.testing.assert_allclose(K[rows, :3, :3], np.broadcast_to(Kt, (len(rows), 3, 3)))
        np.testing.assert_allclose(K[rows, 3:, 3:], np.broadcast_to(Kr, (len(rows), 3, 3)))
    assert stages[0]["K_trans"][0][0] < stages[1]["K_trans"][0][0]  # firmer when grasping


def test_the_sensor_does_not_measure_the_hand(short_demo):
    """The hand acts above the wrist sensor: in free space the hand's force is large (it
    accelerates ~10 kg) while the sensor reads only the tool's small inertial forces."""
    d = short_demo
    free = d.stage == 0
    hand = np.linalg.norm(d.extras["hand_wrench"][free, :3], axis=1)
    sensed = np.linalg.norm(d.wrench[free, :3], axis=1)
    assert hand.max() > 10.0
    assert np.median(sensed) < 1.5 and sensed.max() < 0.3 * hand.max()


def test_the_robot_follows_the_hand(short_demo):
    d = short_demo
    hp = d.extras["hand_pose"]
    err = np.linalg.norm(hp[:, :3] - d.pose[:, :3], axis=1)
    rot = np.linalg.norm(quat_log(quat_mul(hp[:, 3:], quat_conj(d.pose[:, 3:]))), axis=1)
    assert err[-1] < 0.012 and err.max() < 0.03
    assert np.degrees(rot.max()) < 5.0


def test_accel_and_twist_are_consistent(short_demo):
    d = short_demo
    # accel = centred mean acceleration; its integral reproduces the twist
    v_fd = np.gradient(d.twist, d.t, axis=0)
    assert np.corrcoef(v_fd[:, 2], d.accel[:, 2])[0, 1] > 0.95
    # twist = derivative of the pose (finite differences at 100 Hz)
    dp = np.gradient(d.pose[:, :3], d.t, axis=0)
    np.testing.assert_allclose(dp[5:-5], d.twist[5:-5, :3], atol=0.01)


def test_demonstrations_are_deterministic():
    from lfd.sim.tasks import make
    from lfd.sim.teacher import demonstrate

    a = demonstrate(make("pick_shaft", 3, plant="ideal"), 9)
    b = demonstrate(make("pick_shaft", 3, plant="ideal"), 9)
    c = demonstrate(make("pick_shaft", 3, plant="ideal"), 10)
    for name in ("t", "pose", "twist", "accel", "wrench", "gripper", "stage"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name))
    for name in a.parts:
        np.testing.assert_array_equal(a.parts[name], b.parts[name])
    assert json.dumps(a.meta, sort_keys=True, default=str) == \
        json.dumps(b.meta, sort_keys=True, default=str)
    # another teacher seed: other timing and tremor, same scene
    assert a.T != c.T or not np.array_equal(a.pose, c.pose)
    np.testing.assert_array_equal(a.parts["global"][0], c.parts["global"][0])


def test_tremor_shows_in_the_8_12_hz_band_and_only_with_tremor():
    from lfd.sim.tasks import make
    from lfd.sim.teacher import TeacherParams, demonstrate

    calm = TeacherParams(tremor_force_rms=(0.0, 0.0), tremor_torque_rms=(0.0, 0.0))
    shaky = demonstrate(make("mount_gear", 2, plant="ideal"), 4)
    still = demonstrate(make("mount_gear", 2, plant="ideal"), 4, calm)
    p_shaky, r_shaky, _ = _band(shaky.twist[:, :3])
    p_still, _, _ = _band(still.twist[:, :3])
    assert r_shaky > 20.0  # a peak above the higher frequencies
    assert p_shaky > 10.0 * p_still  # and it is the tremor's


def test_an_unknown_skill_and_a_used_task_are_refused():
    from lfd.sim.tasks import make
    from lfd.sim.teacher import demonstrate, hand_script

    task = make("grasp_gear", 0, plant="ideal")
    task.name = "juggle"
    with pytest.raises(ValueError, match="no script for skill 'juggle'"):
        hand_script(task)
    task = make("grasp_gear", 0, plant="ideal")
    task.world.step(3)
    with pytest.raises(ValueError, match="fresh task"):
        demonstrate(task, 0)


# --------------------------------------------------------------------------------------------
# generate_demos: bookkeeping, discards, determinism (one short skill)
# --------------------------------------------------------------------------------------------
def test_generate_demos_discards_failures_and_reproduces(tmp_path, monkeypatch):
    import lfd.sim.teacher as teacher

    real = teacher.demonstrate
    calls = []

    def flaky(task, seed, params=None):
        d = real(task, seed, params)
        calls.append(seed)
        if len(calls) == 1:  # the first attempt "fails" its check
            d.meta["success"] = False
            d.meta["check"] = {"success": False, "reason": "not_grasped", "metrics": {}}
        return d

    monkeypatch.setattr(teacher, "demonstrate", flaky)
    (tmp_path / "grasp_gear").mkdir()
    (tmp_path / "grasp_gear" / "demo_007.npz").write_bytes(b"stale")
    # a file that lfd demos did not write is refused before any simulation, even with overwrite
    with pytest.raises(FileExistsError, match="already holds 1 demonstration"):
        generate_demos("grasp_gear", 1, 5, tmp_path / "grasp_gear", progress=False)
    with pytest.raises(FileExistsError, match="demo_007.npz was not written by lfd demos"):
        generate_demos("grasp_gear", 1, 5, tmp_path / "grasp_gear", progress=False,
                       overwrite=True)
    assert calls == [] and (tmp_path / "grasp_gear" / "demo_007.npz").read_bytes() == b"stale"
    (tmp_path / "grasp_gear" / "demo_007.npz").unlink()
    demos, entry = generate_demos("grasp_gear", 1, 5, tmp_path / "grasp_gear", progress=False)
    assert len(demos) == 1 and entry["kept"] == 1 and entry["discarded"] == 1
    assert entry["discards"][0]["reason"] == "not_grasped"
    assert entry["discards"][0]["task_seed"] == derive_seed("grasp_gear", 5, 0, 0)
    f = entry["files"][0]
    assert f["attempt"] == 1 and f["teacher_seed"] == derive_seed("grasp_gear", 5, 1, 1)
    assert sorted(p.name for p in (tmp_path / "grasp_gear").iterdir()) == ["demo_000.npz"]
    m1 = (tmp_path / MANIFEST_NAME).read_bytes()
    manifest = json.loads(m1)
    assert set(manifest["skills"]) == {"grasp_gear"}
    assert set(manifest["skills"]["grasp_gear"]["packages"]) >= {"lfd", "mujoco", "pin", "numpy"}
    assert verify_manifest(tmp_path) == []

    # regenerating the kept demonstration through the CLI: same content, same manifest entry
    monkeypatch.setattr(teacher, "demonstrate", real)
    out2 = tmp_path / "again"
    assert demos_main(["grasp_gear", "--n", "1", "--seed", "5", "--out",
                       str(out2 / "grasp_gear"), "--quiet"]) == 0
    e2 = json.loads((out2 / MANIFEST_NAME).read_text())["skills"]["grasp_gear"]
    assert e2["discarded"] == 0  # this time attempt 0 passes
    d0 = load_demos(out2 / "grasp_gear")[0]
    assert d0.meta["attempt"] == 0
    # attempt 1 of the first run re-made alone is bit-identical
    from lfd.sim.tasks import make
    from lfd.sim.teacher import demonstrate

    again = demonstrate(make("grasp_gear", f["task_seed"], plant="ideal"), f["teacher_seed"])
    again.meta.update(attempt=1, dataset_seed=5)
    again.save(tmp_path / "redo.npz")
    assert content_digest(tmp_path / "redo.npz") == f["sha256"]

    # tampering is detected
    (tmp_path / "grasp_gear" / "demo_001.npz").write_bytes(
        (tmp_path / "grasp_gear" / "demo_000.npz").read_bytes())
    assert any("not in the manifest" in p for p in verify_manifest(tmp_path))


def test_generate_demos_bad_arguments(tmp_path):
    with pytest.raises(ValueError, match="unknown skill"):
        generate_demos("juggle", 1, 0, tmp_path)
    with pytest.raises(ValueError, match="n must be >= 1"):
        generate_demos("grasp_gear", 0, 0, tmp_path)
    with pytest.raises(ValueError, match="unknown skill"):
        demos_main(["juggle", "--quiet"])


# --------------------------------------------------------------------------------------------
# The dataset in data/demos
# --------------------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def dataset():
    return {s: load_demos(DATA / s) for s in TABLE_I_M}


@needs_data
def test_dataset_has_table_I_counts_and_passes_the_checks(dataset):
    from lfd.sim.tasks import params as P

    for skill, demos in dataset.items():
        assert len(demos) == TABLE_I_M[skill], skill
        for d in demos:
            assert d.meta["skill"] == skill
            assert d.meta["success"] is True and d.meta["check"]["reason"] == "success"
            T = P.DURATION[skill]
            assert abs(d.meta["duration"] - T) <= 0.05 * T + 0.02
            assert d.stage is not None and set(d.stage) == set(range(len(d.meta["stage_names"])))
            assert set(d.meta["frames"]) <= set(d.parts)
        # different part poses per demonstration (the parts of the scene, at the start)
        spread = [np.ptp(np.array([d.parts[p][0, :3] for d in demos]), axis=0).max()
                  for p in demos[0].parts if p not in ("robot", "object", "global")]
        assert max(spread) > 1e-3, skill


@needs_data
def test_dataset_matches_its_manifest():
    assert verify_manifest(DATA) == []
    m = json.loads((DATA / MANIFEST_NAME).read_text())
    assert set(m["skills"]) == set(TABLE_I_M)
    for skill, e in m["skills"].items():
        assert e["kept"] == TABLE_I_M[skill] and e["discarded"] == len(e["discards"])


def _stage_rows(d, name):
    idx = d.meta["stage_names"].index(name) if isinstance(name, str) else name
    return d.stage == idx


@needs_data
def test_insert_shaft_pushes_above_the_click_threshold(dataset):
    from lfd.sim.tasks import params as P

    click_max = P.SHAFT_CLICK_FORCE * (1 + P.BREAKAWAY_SPREAD)
    for d in dataset["insert_shaft"]:
        push = _stage_rows(d, "push")
        fz = d.wrench[push, 2]
        click = P.SHAFT_CLICK_FORCE * d.meta["task"]["click_force_scale"]
        assert fz.max() > click_max and fz.max() > click
        # free space: almost nothing on the sensor
        assert np.median(np.abs(d.wrench[_stage_rows(d, "approach"), 2])) < 1.0
        # quasi-static end of the push: the sensor balances the hand (Newton's third law)
        tail = np.flatnonzero(push)[-20:]
        np.testing.assert_allclose(d.wrench[tail, 2], -d.extras["hand_wrench"][tail, 2], atol=3)


@needs_data
def test_press_pcb_forces_inside_the_window(dataset):
    from lfd.sim.tasks import params as P

    for d in dataset["press_pcb"]:
        info = d.meta["task"]
        need = [P.PCB_PIN_FORCE * (info["pin1_force_scale"] + info["pin2_force_scale"]),
                P.PCB_PIN_FORCE * info["pin3_force_scale"]]
        presses = [i for i, n in enumerate(d.meta["stage_names"]) if n == "press"]
        assert len(presses) == 2
        for i, k in enumerate(presses):
            fz = d.wrench[d.stage == k, 2]
            assert need[i] < fz.max() < P.PCB_DAMAGE_FORCE
        # the scene's own measurement at the board (20 ms average) stays below damage
        assert d.meta["check"]["metrics"]["peak_force"] < P.PCB_DAMAGE_FORCE


@needs_data
def test_light_pushes_exceed_their_latches(dataset):
    from lfd.sim.tasks import params as P

    for skill, latch in (("mount_gear", P.MOUNT_LATCH_FORCE), ("slide_peg", P.PEG_LATCH_FORCE)):
        for d in dataset[skill]:
            fz = d.wrench[_stage_rows(d, "push"), 2]
            assert fz.max() > latch * (1 + P.BREAKAWAY_SPREAD), skill
            assert fz.max() < 60.0, skill  # a light push, not a shove


@needs_data
def test_tremor_is_visible_in_every_long_demonstration(dataset):
    for skill in ("mount_gear", "insert_shaft", "slide_peg", "press_pcb"):
        for d in dataset[skill]:
            v = d.twist[:, :3]
            if skill == "slide_peg":
                # the peg's drop off the chamfers into the tooth gaps is a contact event whose
                # broadband velocity swamps the spectrum: the tremor is measured before it
                v = v[:_stage_rows(d, "twist").nonzero()[0][0]]
            _, hi, lo = _band(v)
            f0 = d.meta["teacher"]["tremor"]["f0_hz"]
            assert 8.0 <= f0 <= 12.0
            assert hi > 10.0, (skill, hi)
            assert lo > 0.5, (skill, lo)


@needs_data
def test_teacher_stiffness_is_stage_dependent(dataset):
    for skill, stiff, soft in (("insert_shaft", "push", "approach"),
                               ("press_pcb", "press", "approach")):
        for d in dataset[skill]:
            st = {s["name"]: s for s in d.meta["teacher"]["stages"]}
            assert np.array(st[stiff]["K_trans"])[2, 2] >= 2000
            assert np.array(st[soft]["K_trans"])[2, 2] <= 400
    from lfd.sim.teacher import TWIST_HAND_ROT_STIFFNESS

    for d in dataset["slide_peg"]:
        st = {s["name"]: s for s in d.meta["teacher"]["stages"]}
        # loose about the tool axis (vertical) while twisting, upright about x, y
        assert math.isclose(np.linalg.eigvalsh(np.array(st["twist"]["K_rot"]))[0],
                            TWIST_HAND_ROT_STIFFNESS)
        assert np.array(st["twist"]["K_rot"])[2, 2] == pytest.approx(TWIST_HAND_ROT_STIFFNESS)


@needs_data
def test_slide_peg_twist_comes_from_the_chamfers(dataset):
    """The teacher's hand never turns (its set-point keeps the start's yaw); the recorded peg
    turns by the amount the trial's teeth needed (the chamfers did it), and the teeth end up
    aligned."""
    from lfd.manifolds import quat_to_matrix
    from lfd.sim.tasks import params as P

    def yaw(q):
        R = quat_to_matrix(q)
        return math.atan2(R[1, 0], R[0, 0])

    for d in dataset["slide_peg"]:
        hand = d.extras["hand_pose"]
        hand_turn = max(abs(math.remainder(yaw(q) - yaw(hand[0, 3:]), 2 * math.pi))
                        for q in hand[:, 3:])
        assert hand_turn < math.radians(1.0)
        turn = abs(math.remainder(yaw(d.pose[-1, 3:]) - yaw(d.pose[0, 3:]), 2 * math.pi))
        assert turn > math.radians(3.0)
        assert d.meta["check"]["success"]
        assert abs(d.meta["check"]["metrics"]["teeth_angle_error_deg"]) < math.degrees(
            P.PEG_TEETH_TOL)


@needs_data
def test_mount_gear_teacher_slides_the_key_to_the_end_wall(dataset):
    """The teacher slides the gear until it stops and keeps it there while pushing down: the key
    ends at the tunnel's end wall (the wall is 0.5 mm past the seat's centre), and the sensor
    sees the wall's push-back along the tunnel, about SLIDE_END_FORCE."""
    from lfd.paper.demos import tunnel_force
    from lfd.sim.teacher import SLIDE_END_FORCE

    for d in dataset["mount_gear"]:
        assert d.meta["check"]["metrics"]["key_from_end_mm"] > 0.2
        assert -2.0 * SLIDE_END_FORCE < tunnel_force(d) < -0.4 * SLIDE_END_FORCE
