"""New part poses (lfd.eval.new_poses and Task's part_offset): fast checks, no skill execution."""

from __future__ import annotations

import json
import math

import mujoco
import numpy as np
import pytest

from lfd.manifolds import pose_inv, pose_mul, quat_to_matrix, yaw_of
from lfd.paper.tables import new_poses as G
from lfd.sim.tasks import make
from lfd.sim.tasks.common import MOVABLE_FIXTURES

pytestmark = pytest.mark.sim

SEED = 7


def _fixture_geoms(task) -> np.ndarray:
    """Ids of the geoms of the fixture body and its children (sliders)."""
    m = task.model
    fx = m.body(MOVABLE_FIXTURES[task.name]).id
    out = []
    for g in range(m.ngeom):
        b = m.geom_bodyid[g]
        while b > 0 and b != fx:
            b = m.body_parentid[b]
        if b == fx:
            out.append(g)
    return np.array(out)


def _geom_poses(task, ids) -> np.ndarray:
    mujoco.mj_forward(task.model, task.data)
    d = task.data
    return np.array([np.concatenate([d.geom_xpos[g], d.geom_xmat[g]]) for g in ids])


@pytest.mark.parametrize("skill", G.SKILLS)
def test_zero_offset_is_the_same_scene(skill):
    a = make(skill, SEED)
    b = make(skill, SEED, part_offset=(0.0, 0.0, 0.0))
    c = G.make_displaced(skill, SEED, G.Offset(0.0, 0.0))
    for t in (b, c):
        assert t.part_offset is None
        assert t.info == a.info
        np.testing.assert_array_equal(t.q0, a.q0)
        np.testing.assert_array_equal(t.fixture_pose, a.fixture_pose)
        np.testing.assert_array_equal(t.model.geom_pos, a.model.geom_pos)
        np.testing.assert_array_equal(t.model.body_pos, a.model.body_pos)
        np.testing.assert_array_equal(t.model.body_quat, a.model.body_quat)


@pytest.mark.parametrize("skill", G.SKILLS)
def test_offset_moves_the_fixture_rigidly_and_nothing_else(skill):
    a = make(skill, SEED)
    off = G.Offset(0.12, 40.0, direction_deg=60.0)
    b = G.make_displaced(skill, SEED, off)
    # the fixture: translated by (dx, dy), rotated by yaw about its own axis
    np.testing.assert_allclose(b.fixture_pose[:2], a.fixture_pose[:2] + [off.dx, off.dy],
                               atol=1e-12)
    assert b.fixture_pose[2] == a.fixture_pose[2]
    dyaw = yaw_of(b.fixture_pose[3:]) - yaw_of(a.fixture_pose[3:])
    assert math.isclose(math.remainder(dyaw - off.yaw, 2 * math.pi), 0.0, abs_tol=1e-9)
    np.testing.assert_allclose(b.nominal_fixture_pose, a.fixture_pose, atol=0)
    body = MOVABLE_FIXTURES[skill]
    np.testing.assert_allclose(b.body_pose(body), b.fixture_pose, atol=1e-9)
    # every geom of the fixture keeps its pose relative to the fixture
    ids = _fixture_geoms(a)
    assert len(ids) > 3
    ga, gb = _geom_poses(a, ids), _geom_poses(b, ids)
    for F, g in ((a.fixture_pose, ga), (b.fixture_pose, gb)):
        R = quat_to_matrix(F[3:])
        g[:, :3] = (g[:, :3] - F[:3]) @ R
        g[:, 3:] = np.einsum("ji,njk->nik", R, g[:, 3:].reshape(-1, 3, 3)).reshape(-1, 9)
    np.testing.assert_allclose(gb, ga, atol=1e-9)
    # the draws, the robot's start and the part in the hand are those of the seed
    info = {k: v for k, v in b.info.items() if not k.startswith("part_offset")}
    assert info == a.info
    assert b.info["part_offset_body"] == body
    np.testing.assert_allclose(b.info["part_offset_yaw"], off.yaw)
    np.testing.assert_array_equal(b.q0, a.q0)
    np.testing.assert_allclose(b.start_tcp, a.start_tcp, atol=1e-12)
    # the task frames that are attached to the fixture move with it
    for name, Fa in a.true_frames().items():
        Fb = b.true_frames()[name]
        if name == "robot":
            np.testing.assert_allclose(Fb, Fa, atol=1e-12)
        else:
            rel_a = pose_mul(pose_inv(a.fixture_pose), Fa)
            rel_b = pose_mul(pose_inv(b.fixture_pose), Fb)
            np.testing.assert_allclose(rel_b[:3], rel_a[:3], atol=1e-9)
            assert abs(abs(float(rel_b[3:] @ rel_a[3:])) - 1.0) < 1e-9


def test_offset_geometry():
    o = G.Offset(0.2, 30.0, direction_deg=90.0)
    assert math.isclose(o.dx, 0.0, abs_tol=1e-15) and math.isclose(o.dy, 0.2)
    assert math.isclose(o.yaw, math.radians(30.0))
    assert o.part_offset == (o.dx, o.dy, o.yaw)
    assert G.Offset().is_zero and not o.is_zero
    levels = G.offset_levels([0.0, 0.1, 0.3], [0.0, 45.0])
    assert [(x.shift_m, x.yaw_deg) for x in levels] == [(0, 0), (0.1, 0), (0.3, 0), (0, 45)]


@pytest.mark.parametrize("bad", [(0.1, 0.0), (0.1, 0.0, 0.0, 0.0), ("a", 0, 0),
                                 (float("nan"), 0, 0), (0, 0, float("inf")), (1.2, 0.0, 0.0),
                                 (0.0, 0.0, 4.0), 3.0])
def test_bad_part_offset_is_an_error(bad):
    with pytest.raises(ValueError, match="part_offset"):
        make("insert_shaft", 0, part_offset=bad)


def test_bad_inputs_are_errors(tmp_path):
    with pytest.raises(ValueError, match="no movable fixture"):
        make("pick_peg", 0, part_offset=(0.05, 0.0, 0.0))
    with pytest.raises(ValueError, match="no movable fixture"):
        G.make_displaced("grasp_gear", 0, G.Offset(0.05))
    with pytest.raises(TypeError, match="Offset"):
        G.make_displaced("insert_shaft", 0, (0.05, 0.0, 0.0))
    with pytest.raises(ValueError, match="shift_m"):
        G.Offset(-0.1)
    with pytest.raises(ValueError, match="finite"):
        G.Offset(0.1, float("nan"))
    with pytest.raises(ValueError, match="number"):
        G.Offset("10 cm")
    with pytest.raises(ValueError, match="repeated"):
        G.offset_levels([0.0, 0.1, 0.1], [0.0])
    with pytest.raises(ValueError, match="unknown method"):
        G.run_new_poses(1, skills=["insert_shaft"], methods=["nope"], out_dir=tmp_path)
    with pytest.raises(ValueError, match="movable fixture"):
        G.run_new_poses(1, skills=["pick_shaft"], methods=["ours"], out_dir=tmp_path)
    with pytest.raises(ValueError, match="trials"):
        G.run_new_poses(0, out_dir=tmp_path)
    with pytest.raises(FileNotFoundError, match="lfd sweep new-poses"):
        G.load_new_poses(tmp_path)


@pytest.mark.parametrize("offset,reason", [
    (G.Offset(0.0, 0.0), "feasible"),
    (G.Offset(0.3, 90.0, direction_deg=90.0), "feasible"),
    (G.Offset(0.6, 0.0, direction_deg=90.0), "off_table"),
    (G.Offset(0.4, 0.0, direction_deg=180.0), "collides_with_robot"),
    (G.Offset(0.3, 0.0, direction_deg=0.0), "out_of_reach"),
])
def test_feasibility_names_the_failure(offset, reason):
    task = G.make_displaced("insert_shaft", SEED, offset)
    q = task.data.qpos.copy()
    ok, why, metrics = G.feasibility(task)
    assert why == reason and ok == (reason == "feasible")
    np.testing.assert_array_equal(task.data.qpos, q)  # the world is left in its start state
    json.dumps(metrics)


def test_sweep_writes_results_with_named_failures(tmp_path):
    from lfd.eval.trials import METHODS

    calls = []

    def hold(task, seed):  # holds the start pose: a fast method that never succeeds
        calls.append((task.name, seed, tuple(task.fixture_pose[:2].round(4))))
        return {"held": True}

    METHODS["_test_hold"] = hold
    try:
        summary, df = G.run_new_poses(
            2, 3, skills=["insert_shaft"], methods=["_test_hold", "manual"], shifts_m=[0.0, 0.3],
            yaws_deg=[0.0, 45.0], direction_deg=0.0, n_jobs=1, progress=False,
            out_dir=tmp_path, name="np_test")
    finally:
        del METHODS["_test_hold"]
    assert len(df) == 3 * 2 * 2  # offsets x trials x methods
    far = df[df["shift_m"] == 0.3]
    assert set(far["reason"]) == {"out_of_reach"} and not far["success"].any()
    # the method is not run on an infeasible scene; the same seeds at every offset
    assert len(calls) == 4
    assert set(df["seed"]) == {calls[0][1], calls[1][1]}
    assert (df.loc[df["shift_m"] == 0.3, "dx"] == 0.3).all()
    back, meta = G.load_new_poses(tmp_path, "np_test")
    assert list(back.columns) == G.TRIAL_COLUMNS and len(back) == len(df)
    assert meta["command"].startswith("lfd sweep new-poses --trials 2 --seed 3 --tuning")
    assert "--dir" in meta["command"] and meta["errors"] == 0
    assert meta["shifts_m"] == [0.0, 0.3] and meta["direction_deg"] == 0.0
    assert len(meta["trial_seeds"]) == 2 and meta["provenance"]["versions"]["mujoco"]
    row = summary[(summary["method"] == "_test_hold") & (summary["shift_m"] == 0.3)].iloc[0]
    assert row["trials"] == 2 and row["successes"] == 0 and row["ci_low"] == 0.0
    assert row["failures"] == "out_of_reach:2"
    curves = G.success_curves(summary)
    zero = curves[(curves["level"] == 0) & (curves["method"] == "_test_hold")]
    assert sorted(zero["axis"]) == ["shift", "yaw"]


def test_render_scene_shape():
    img = G.render_scene("press_pcb", SEED, G.Offset(0.2, 30.0), width=64, height=48)
    assert img.shape == (48, 64, 3) and img.dtype == np.uint8 and img.std() > 0
