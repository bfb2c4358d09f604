"""The perception model: perceived task frames with a per-trial registration error
(lfd.sim.tasks.params.PERCEPTION, lfd.sim.tasks.common.perceive / perception_errors)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from lfd.manifolds import quat_to_matrix
from lfd.sim.tasks import make
from lfd.sim.tasks import params as P
from lfd.sim.tasks.common import perceive, perception_errors


def _yaw(q):
    R = quat_to_matrix(q)
    return math.atan2(R[1, 0], R[0, 0])


def test_levels_are_ordered_and_named():
    names = list(P.PERCEPTION)
    assert names[0] == "exact" and P.DEFAULT_PERCEPTION in names
    sig = np.array([P.PERCEPTION[n].scaled() for n in names])
    assert np.all(sig[0] == 0.0)
    assert np.all(np.diff(sig, axis=0) > 0)  # each level strictly worse than the one before
    for lv in P.PERCEPTION.values():
        assert lv.source
    with pytest.raises(ValueError, match="unknown perception level 'gps'.*exact"):
        P.perception_level("gps")


@settings(max_examples=50, deadline=None)
@given(seed=st.integers(0, 2**63 - 1))
def test_errors_are_common_random_numbers_across_levels(seed):
    """One seed, one error direction: a level's error is the unit draw times its sigmas."""
    unit = perception_errors(seed, P.PerceptionLevel("unit", 1.0, 1.0, 1.0, ""))
    for lv in P.PERCEPTION.values():
        e = perception_errors(seed, lv)
        assert set(e) == set(P.PERCEIVED_FRAMES)
        for f in e:
            np.testing.assert_array_equal(e[f], unit[f] * lv.scaled())


@settings(max_examples=50, deadline=None)
@given(dx=st.floats(-0.01, 0.01), dy=st.floats(-0.01, 0.01), dz=st.floats(-0.01, 0.01),
       dyaw=st.floats(-0.2, 0.2), yaw=st.floats(-3.0, 3.0))
def test_perceive_moves_and_turns_about_the_vertical(dx, dy, dz, dyaw, yaw):
    pose = np.array([0.5, 0.1, 0.08, math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2)])
    out = perceive(pose, np.array([dx, dy, dz, dyaw]))
    np.testing.assert_allclose(out[:3], pose[:3] + [dx, dy, dz], atol=1e-15)
    assert abs(np.linalg.norm(out[3:]) - 1.0) < 1e-12
    turn = math.remainder(_yaw(out[3:]) - yaw - dyaw, 2 * math.pi)
    assert abs(turn) < 1e-9


def test_errors_have_the_levels_spread():
    """Over many seeds the draws are zero-mean with the level's standard deviations."""
    lv = P.PERCEPTION["camera"]
    e = np.array([perception_errors(s, lv)["global"] for s in range(4000)])
    np.testing.assert_allclose(e.mean(axis=0) / lv.scaled(), 0.0, atol=0.06)
    np.testing.assert_allclose(e.std(axis=0) / lv.scaled(), 1.0, atol=0.05)


@pytest.mark.sim
def test_exact_is_the_truth_and_the_scene_is_the_same_at_every_level():
    exact = make("press_pcb", 11, perception="exact")
    cam = make("press_pcb", 11, perception="camera")
    for n, p in exact.true_frames().items():
        np.testing.assert_array_equal(exact.frames()[n], p)
    # the scene (every draw of the trial) does not depend on the level
    a = {k: v for k, v in exact.info.items() if not k.startswith("perception")}
    b = {k: v for k, v in cam.info.items() if not k.startswith("perception")}
    assert a == b
    np.testing.assert_array_equal(exact.q0, cam.q0)
    for n in exact.true_frames():
        np.testing.assert_array_equal(exact.true_frames()[n], cam.true_frames()[n])
    # the robot frame is the robot's own (encoders): never perturbed
    np.testing.assert_array_equal(cam.frames()["robot"], cam.true_frames()["robot"])
    err = cam.perception_error["global"]
    np.testing.assert_allclose(cam.frames()["global"][:3] - cam.true_frames()["global"][:3],
                               err[:3], atol=1e-15)
    s = cam.perception_summary()
    assert s["perception_pos_mm"] == pytest.approx(1e3 * np.linalg.norm(err[:3]))
    assert s["perception_yaw_deg"] == pytest.approx(abs(math.degrees(err[3])))
    assert cam.info["perception"] == "camera"
    assert exact.perception_summary() == {"perception_pos_mm": 0.0, "perception_yaw_deg": 0.0}


@pytest.mark.sim
def test_unknown_level_is_refused_before_building():
    with pytest.raises(ValueError, match="unknown perception level"):
        make("press_pcb", 0, perception="perfect")
