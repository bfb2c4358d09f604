"""The whole-assembly chain (lfd.eval.assembly): the combined scene and the chain's bookkeeping.

Fast tests build the scene and check its parts, fixtures, welds and views; the full chain (all
seven learned skills, ~1 min of CPU) is marked slow.
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from lfd.eval import assembly as A
from lfd.manifolds import pose_inv, pose_mul
from lfd.sim.tasks import SKILLS
from lfd.sim.tasks import params as P


@pytest.fixture(scope="module")
def scene():
    return A.AssemblyScene(3)


def test_chain_order_is_the_papers():
    assert A.CHAIN == ("grasp_gear", "mount_gear", "pick_shaft", "insert_shaft", "pick_peg",
                       "slide_peg", "press_pcb")
    assert list(A.CHAIN) == SKILLS
    # every placing skill follows the pick of its part
    for pick, part in A.PICKED.items():
        placer = next(s for s, p in A.PLACED.items() if p == part)
        assert A.CHAIN.index(placer) == A.CHAIN.index(pick) + 1


def test_schedule():
    sched = A.chain_schedule()
    skills = [n for k, n, _ in sched if k == "skill"]
    assert skills == list(A.CHAIN)
    assert [k for k, _, _ in sched].count("transfer") == 6
    for k, n, d in sched:
        if k == "skill":
            assert d == pytest.approx(P.DURATION[n] + P.SETTLE)
        else:
            assert d > A.T_LIFT + A.T_MOVE


def test_scene_contains_every_part_and_fixture(scene):
    m = scene.model
    for body in ("gear", "shaft", "peg", "pedestal", "rack", "peg_holder", "motor_casing",
                 "motor_base", "pcb_a", "pcb_b", "plunger", "seat_latch", "washer"):
        assert m.body(body).id > 0
    for joint in ("plunger_slide", "seat_latch_slide", "washer_slide", "pcb_a_slide",
                  "pcb_b_slide", "gear_free", "shaft_free", "peg_free"):
        assert m.joint(joint).id >= 0
    for part in ("gear", "shaft", "peg"):
        eid = m.equality(f"hold_{part}").id
        assert scene.data.eq_active[eid] == 0  # nothing held at the start
    for cam in ("assembly", "cam_loading", "cam_casing", "cam_pcb"):
        assert m.camera(cam).id >= 0
    # the washer rides in the gear (a child of the free gear body)
    assert m.body_parentid[m.body("washer").id] == m.body("gear").id


def test_stations_are_separate(scene):
    xy = {p: scene.body_pose(p)[:2] for p in ("gear", "shaft", "peg")}
    xy["casing"] = scene.casing_pose[:2]
    xy["pcb"] = scene.views["press_pcb"].fixture_pose[:2]
    names = list(xy)
    for i, a in enumerate(names):
        for b in names[i + 1:]:
            assert np.linalg.norm(xy[a] - xy[b]) > 0.1, (a, b)
    # the parts stand where their pick views expect them (rest pose shifted to the station)
    for skill, part in A.PICKED.items():
        rest = scene.views[skill].part_rest
        np.testing.assert_allclose(scene.body_pose(part)[:3], rest[:3], atol=1e-9)


def test_views_share_the_casing_and_checks_run(scene):
    v = scene.views
    for s in ("mount_gear", "insert_shaft", "slide_peg"):
        np.testing.assert_allclose(v[s].fixture_pose, scene.casing_pose)
    # before anything happened every check fails for the physical reason of an untouched scene
    expect = {"grasp_gear": "not_grasped", "pick_shaft": "not_grasped",
              "pick_peg": "not_grasped", "insert_shaft": "not_inserted",
              "press_pcb": "pins_not_seated"}
    for s, reason in expect.items():
        v[s].init_monitors()
        ok, r, _ = v[s].check()
        assert not ok and r == reason, (s, r)


def test_hole_clears_the_tunnel():
    x0 = P.GEAR_KEY_X - 0.5 * P.TUNNEL_WIDTH
    half_t = A.HOLE_WALL_OUTER * math.tan(math.pi / P.HOLE_SIDES) * 1.02
    assert math.hypot(A.HOLE_WALL_OUTER, half_t) < x0
    assert A.CASING_COLUMN < x0
    # the washer lets the shaft pass; the ribs pass the gear's bore
    assert A.WASHER_INNER > P.SHAFT_RADIUS + 0.001
    assert P.PEG_RIB_OUTER < P.GEAR_BORE_RADIUS


def test_weld_holds_the_part_where_it_is(scene):
    w = scene.world
    before = scene.part_in_tcp("gear")
    scene.hold("gear")
    try:
        assert scene.held == "gear"
        w.step(50)
        np.testing.assert_allclose(scene.part_in_tcp("gear"), before, atol=1e-4)
    finally:
        scene.release()
    assert scene.held is None
    assert scene.model.body_gravcomp[scene.model.body("gear").id] == 0.0


def test_grasp_correction_is_identity_for_the_nominal_grasp(scene):
    v = scene.views["mount_gear"]
    v.gear_in_tcp = A._nominal_in_tcp("mount_gear")
    C = A.grasp_correction(scene, "mount_gear")
    np.testing.assert_allclose(C, [0, 0, 0, 1, 0, 0, 0], atol=1e-12)
    # a 2 mm offset along the TCP's x moves the frames by 2 mm, not the orientation
    off = v.gear_in_tcp.copy()
    off[0] += 0.002
    v.gear_in_tcp = off
    C = A.grasp_correction(scene, "mount_gear")
    assert np.linalg.norm(C[:3]) == pytest.approx(0.002, abs=1e-9)
    np.testing.assert_allclose(np.abs(C[3]), 1.0, atol=1e-12)
    # the corrected frame puts the offset part where the nominal grasp puts the nominal part
    S = v.start_pose()
    S_nom = pose_mul(pose_inv(C), S)
    np.testing.assert_allclose(pose_mul(S, v.gear_in_tcp)[:3],
                               pose_mul(S_nom, A._nominal_in_tcp("mount_gear"))[:3], atol=1e-9)


def test_bad_input():
    with pytest.raises(ValueError, match="grasp"):
        A.AssemblyScene(0, grasp="glue")
    with pytest.raises(ValueError, match="method"):
        A.run_assembly(0, method="replay")


def test_seed_decides_the_scene():
    a, b = A.AssemblyScene(5), A.AssemblyScene(5)
    np.testing.assert_array_equal(a.casing_pose, b.casing_pose)
    assert a.info == b.info
    assert a.views["press_pcb"].pin_force == b.views["press_pcb"].pin_force
    c = A.AssemblyScene(6)
    assert not np.allclose(a.casing_pose, c.casing_pose)


@pytest.mark.slow
def test_full_chain_runs_and_records(tmp_path):
    res = A.run_assembly(0, video=tmp_path / "chain.mp4", fps=5, width=160, height=120,
                         still_size=(160, 120))
    assert [o.skill for o in res.outcomes] == list(A.CHAIN)
    assert (tmp_path / "chain.mp4").stat().st_size > 10_000
    assert res.video_frames > 5 * res.sim_time * 0.9
    assert set(res.stills) == set(A.CHAIN)
    for o in res.outcomes:
        assert o.reason == "success" or not o.success
        assert o.duration == pytest.approx(P.DURATION[o.skill] + P.SETTLE, abs=2e-3)
    res.save_json(tmp_path / "r.json")
    back = A.AssemblyResult.load_json(tmp_path / "r.json")
    assert [o.reason for o in back.outcomes] == [o.reason for o in res.outcomes]
    assert back.provenance == res.provenance and res.provenance["tuning"]
    assert res.provenance["results_hash"] and "--tuning" in res.command


def test_a_record_without_the_provenance_block_loads_with_its_old_versions(tmp_path):
    """Records written before the ``provenance`` block kept ``versions`` with the short commit
    ``git``: they load, with that in the block and no results hash (pages call them stale)."""
    rec = {"seed": 0, "grasp": "weld", "method": "ours", "outcomes": [], "info": {},
           "sim_time": 1.0, "wall_s": 1.0, "learn_s": 0.1, "build_s": 0.1,
           "versions": {"lfd": "0.1.0", "git": "6ab1411"}, "command": "lfd assembly --seed 0",
           "n_success": 0}
    (tmp_path / "old.json").write_text(json.dumps(rec))
    back = A.AssemblyResult.load_json(tmp_path / "old.json")
    assert back.provenance == {"commit": "6ab1411", "versions": {"lfd": "0.1.0"}}
    assert "results_hash" not in back.to_dict()["provenance"]
