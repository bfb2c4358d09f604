"""Rendering helpers of the book's simulated figures (Fig. 1, Fig. 4)."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from lfd.paper import scenes as F
from lfd.sim.oracle import plan
from lfd.sim.tasks import SKILLS, make

pytestmark = pytest.mark.sim


def test_view_from_eye_round_trip():
    v = F.View.from_eye((0.5, 0.0, 0.1), (0.8, -0.3, 0.4))
    assert v.distance == pytest.approx(np.sqrt(0.27))
    assert v.azimuth == pytest.approx(135.0)
    assert v.elevation == pytest.approx(-np.degrees(np.arcsin(0.3 / np.sqrt(0.27))))


def test_every_skill_has_a_moment_in_its_plan():
    for skill in SKILLS:
        task = make(skill, 0)
        segs = plan(task)
        t, i = F._moment_time(segs, F.MOMENTS[skill])
        assert 0.0 < t < task.T
        assert segs[i].label == F.MOMENTS[skill].label
        stages = F._stages(segs)
        assert stages[0][1] == 0.0 and stages[-1][2] == pytest.approx(task.T)


def test_projection_hits_rendered_markers():
    """Project world points and find magenta spheres drawn there (within 2 px)."""
    task = make("press_pcb", 0)
    pts = np.array([[0.62, 0.05, 0.1], [0.5, -0.05, 0.07], [0.6, -0.06, 0.066]])
    extra = [dict(gtype=mujoco.mjtGeom.mjGEOM_SPHERE, size=(0.004, 0, 0), pos=p,
                  rgba=(1, 0, 1, 1)) for p in pts]
    for cam in ("closeup", F.View((0.55, 0.0, 0.06), 0.5, -120.0, -35.0)):
        shot = F.render_scene(task.model, task.data, cam, width=320, height=240, extra=extra,
                              background=False)
        img = shot.image.astype(int)
        ys, xs = np.nonzero((img[..., 0] > 200) & (img[..., 1] < 80) & (img[..., 2] > 200))
        for u, v in shot.project(pts):
            near = np.hypot(xs - u, ys - v) < 8
            assert near.any()
            assert np.hypot(xs[near].mean() - u, ys[near].mean() - v) < 2.0


def test_render_restores_the_model_and_paints_the_void():
    task = make("slide_peg", 0)
    m = task.model
    group, rgba = m.geom_group.copy(), m.geom_rgba.copy()
    amb = m.vis.headlight.ambient.copy()
    hide = F.robot_geoms(task, keep=("peg",))
    glass = {g: (1.0, 0.0, 0.0, 0.3) for g in F._named_geoms(task, ("casing_",))}
    shot = F.render_scene(m, task.data, "closeup", width=160, height=120, hide=hide, rgba=glass)
    assert np.array_equal(m.geom_group, group) and np.array_equal(m.geom_rgba, rgba)
    assert np.array_equal(m.vis.headlight.ambient, amb)
    corner = shot.image[0, 0].astype(float) / 255.0  # the void behind the table: sky, not black
    assert np.allclose(corner, F.SKY[0], atol=0.02)
