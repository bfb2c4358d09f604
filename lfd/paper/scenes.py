"""Rendered figures of the simulated cell: the paper's Fig. 1 (skills) and Fig. 4 (workcell).

Everything the book pages ``fig1_skills`` and ``fig4_workcell`` show is computed here; the pages
only call these functions and display what they return.

* **Fig. 1** (:func:`skill_shots`, :func:`fig1_skills`): each of the seven skills of Table I is
  run by its oracle (:mod:`lfd.sim.oracle`, the true part poses) up to a *telling moment* of its
  plan (:data:`MOMENTS`: a stage and how far into it), stopped there, and rendered from the
  skill's ``closeup`` camera. Each tile gets a timeline of the skill's stages (the oracle's
  segment labels, merged) with the moment marked, and the wrist force measured at that moment.
* **Fig. 4** (:func:`workcell_panels`, :func:`fig4_workcell`): the whole cell. In the simulation
  every skill is its own scene holding only the fixture and the part of that skill, all at the
  same assembly or loading spot; the overview *composes* the scenes: the robot and the gear of
  ``grasp_gear``, the casing of ``mount_gear``, the PCB base of ``press_pcb`` and the shaft and
  peg holders of the pick skills, the last three moved apart (:data:`WORKCELL_OFFSETS`). The
  close-ups show the motor's internals (at the end of oracle runs or at the start of a trial),
  with the robot hidden and some geoms made translucent (the casing around the shaft's hole, the
  peg around the shaft, the PCB over its pins).

Rendering: MuJoCo's offscreen renderer on the CPU through EGL. MuJoCo picks its GL backend when
it is first imported, so import this module first (it sets ``MUJOCO_GL=egl`` if unset) or set
the variable yourself. The black void behind the table is replaced by a light gradient
(segmentation passes find the background pixels) and the headlight is brightened for the render. The
geoms of other scenes are added to the rendered scene as primitives (:class:`Overlay`); world
points are projected to pixels with the scene's own camera frustum (:meth:`Shot.project`) to place
labels. Everything is deterministic for a given seed (the seeds are written into the captions).
"""

from __future__ import annotations

import os

os.environ.setdefault("MUJOCO_GL", "egl")

import math  # noqa: E402
import time  # noqa: E402
from collections.abc import Sequence  # noqa: E402
from dataclasses import dataclass, field  # noqa: E402

import matplotlib  # noqa: E402
import matplotlib.pyplot as plt  # noqa: E402
import mujoco  # noqa: E402
import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402

from lfd.manifolds import pose_mul  # noqa: E402
from lfd.sim import world as sim_world  # noqa: E402
from lfd.sim.oracle import Recording, execute, plan  # noqa: E402
from lfd.sim.tasks import FORCEFUL_SKILLS, SKILLS, Task, make  # noqa: E402
from lfd.sim.tasks import params as P  # noqa: E402
from lfd.sim.tasks.common import pose_from  # noqa: E402
from lfd.sim.tasks.slide_peg import RIB_TOP, SHAFT_TOP  # noqa: E402

__all__ = [
    "MOMENTS",
    "Moment",
    "PAPER_STAGES",
    "PAPER_SIZES_CM",
    "WORKCELL_OFFSETS",
    "View",
    "Overlay",
    "Shot",
    "render_scene",
    "task_overlay",
    "robot_geoms",
    "SkillShot",
    "skill_shot",
    "skill_shots",
    "fig1_skills",
    "fig1_caption",
    "fig1_values",
    "Panel",
    "workcell_panels",
    "fig4_workcell",
    "fig4_caption",
    "part_sizes",
    "skill_mechanisms",
    "stage_table",
    "workcell_layout",
    "save_figures",
]

# ------------------------------------------------------------------------------------------
# What the paper says (typed from the paper's Sec. VI-A)
# ------------------------------------------------------------------------------------------
#: Stages of each skill as named in the paper's Sec. VI-A (the pick skills are not described).
PAPER_STAGES: dict[str, tuple[str, ...]] = {
    "grasp_gear": (),
    "mount_gear": ("approaching", "sliding", "pushing"),
    "pick_shaft": (),
    "insert_shaft": ("approaching", "wiggling", "pushing"),
    "pick_peg": (),
    "slide_peg": ("attaching", "sliding", "twisting", "pushing"),
    "press_pcb": ("approaching", "pressing", "transition", "pressing", "retreating"),
}

#: Part sizes given in the paper's Sec. VI-A [cm].
PAPER_SIZES_CM: dict[str, tuple[float, float, float]] = {
    "motor": (16.5, 14.6, 15.0),
    "PCB": (15.6, 7.5, 0.2),
    "spur gear": (11.5, 11.5, 3.7),
    "drive shaft": (1.6, 1.6, 15.0),
    "peg": (2.4, 2.4, 10.2),
}

# ------------------------------------------------------------------------------------------
# Fig. 1: the telling moment of each skill
# ------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Moment:
    """A moment of an oracle plan: ``fraction`` of the way through the ``occurrence``-th
    segment labelled ``label`` (0-based); ``why`` says what the image shows."""

    label: str
    occurrence: int
    fraction: float
    why: str


#: The moment rendered for each skill in Fig. 1.
MOMENTS: dict[str, Moment] = {
    "grasp_gear": Moment("lift", 0, 0.7, "the gear, held by its hub, leaves the pedestal"),
    "mount_gear": Moment("slide", 0, 0.55, "the gear's key slides along the casing's tunnel"),
    "pick_shaft": Moment("lift", 0, 0.7, "the shaft is drawn out of its rack hole"),
    "insert_shaft": Moment("push", 0, 0.75,
                           "the shaft, through the gear, is pushed stiffly onto the click"),
    "pick_peg": Moment("lift", 0, 0.7, "the peg is drawn out of its holder ring"),
    "slide_peg": Moment("twist", 0, 0.7,
                        "the peg, around the shaft, twists compliantly to find the teeth"),
    "press_pcb": Moment("press", 1, 0.8, "the closed fingers press the board onto pins 1-2"),
}


def _moment_time(segments, moment: Moment) -> tuple[float, int]:
    """Time from the plan's start of ``moment`` and the index of its segment."""
    t, seen = 0.0, 0
    for i, seg in enumerate(segments):
        if seg.label == moment.label:
            if seen == moment.occurrence:
                return t + moment.fraction * seg.T, i
            seen += 1
        t += seg.T
    raise ValueError(f"the plan has no segment {moment.label!r} #{moment.occurrence}")


def _stages(segments) -> list[tuple[str, float, float]]:
    """The plan's stages: consecutive segments with the same label merged, as
    ``(label, t_start, t_end)``."""
    out: list[tuple[str, float, float]] = []
    t = 0.0
    for seg in segments:
        if out and out[-1][0] == seg.label:
            out[-1] = (seg.label, out[-1][1], t + seg.T)
        else:
            out.append((seg.label, t, t + seg.T))
        t += seg.T
    return out


# ------------------------------------------------------------------------------------------
# Rendering machinery
# ------------------------------------------------------------------------------------------
#: Background gradient (top, bottom) that replaces MuJoCo's black void.
SKY = (np.array([0.93, 0.95, 0.98]), np.array([0.76, 0.80, 0.87]))
#: Headlight used for the figures (MuJoCo's default 0.1 ambient leaves shadows black).
HEADLIGHT = {"ambient": (0.32, 0.32, 0.32), "diffuse": (0.45, 0.45, 0.45)}
_PRIMITIVES = {int(mujoco.mjtGeom.mjGEOM_BOX), int(mujoco.mjtGeom.mjGEOM_CYLINDER),
               int(mujoco.mjtGeom.mjGEOM_CAPSULE), int(mujoco.mjtGeom.mjGEOM_SPHERE),
               int(mujoco.mjtGeom.mjGEOM_ELLIPSOID)}
_HIDDEN_GROUP = 5


@dataclass(frozen=True)
class View:
    """A free camera: looks at ``lookat`` from ``distance`` [m], ``azimuth`` and ``elevation``
    [deg] (MuJoCo's convention: elevation < 0 looks down)."""

    lookat: tuple[float, float, float]
    distance: float
    azimuth: float
    elevation: float

    @classmethod
    def from_eye(cls, target: Sequence[float], eye: Sequence[float]) -> View:
        """The view from ``eye`` towards ``target`` (as the tasks' ``closeup()`` gives them)."""
        target, eye = np.asarray(target, float), np.asarray(eye, float)
        d = target - eye
        dist = float(np.linalg.norm(d))
        return cls(tuple(float(v) for v in target), dist,
                   math.degrees(math.atan2(d[1], d[0])), math.degrees(math.asin(d[2] / dist)))

    def moved(self, *, distance: float = 1.0, azimuth: float = 0.0, elevation: float = 0.0,
              lookat: Sequence[float] = (0.0, 0.0, 0.0)) -> View:
        """This view scaled in distance and turned by the given angles [deg]."""
        return View(tuple(float(a + b) for a, b in zip(self.lookat, lookat)),
                    self.distance * distance, self.azimuth + azimuth,
                    self.elevation + elevation)

    def camera(self) -> mujoco.MjvCamera:
        cam = mujoco.MjvCamera()
        cam.type = mujoco.mjtCamera.mjCAMERA_FREE
        cam.lookat[:] = self.lookat
        cam.distance = self.distance
        cam.azimuth = self.azimuth
        cam.elevation = self.elevation
        return cam


@dataclass
class Overlay:
    """Geoms of another scene drawn into the rendered one, moved by ``offset`` [m].

    ``geoms`` are geom ids of ``model``; their current world poses are read from ``data``;
    ``alpha`` (if given) overrides the opacity of all of them, ``rgba`` (geom id -> rgba) the
    colour of single ones. Only primitive geoms (box, cylinder, capsule, sphere, ellipsoid) are
    drawn, which are all the parts and fixtures of the task scenes.
    """

    model: mujoco.MjModel
    data: mujoco.MjData
    geoms: Sequence[int]
    offset: Sequence[float] = (0.0, 0.0, 0.0)
    alpha: float | None = None
    rgba: dict = field(default_factory=dict)


@dataclass
class Shot:
    """A rendered image and the camera that took it (for projecting points to pixels)."""

    image: np.ndarray
    cam_pos: np.ndarray
    cam_forward: np.ndarray
    cam_up: np.ndarray
    near: float
    top: float
    bottom: float
    center: float
    seconds: float = 0.0

    @property
    def size(self) -> tuple[int, int]:
        return self.image.shape[1], self.image.shape[0]

    def project(self, points) -> np.ndarray:
        """Pixel coordinates ``(u, v)`` (u right, v down, origin top-left) of world points
        ``(n, 3)``; points behind the camera get NaN."""
        pts = np.atleast_2d(np.asarray(points, float))
        f = self.cam_forward / np.linalg.norm(self.cam_forward)
        up = self.cam_up / np.linalg.norm(self.cam_up)
        right = np.cross(f, up)
        rel = pts - self.cam_pos
        z = rel @ f
        x = rel @ right
        y = rel @ up
        W, H = self.size
        half_h = 0.5 * (self.top - self.bottom)
        half_w = half_h * W / H
        with np.errstate(divide="ignore", invalid="ignore"):
            xn = (self.near * x / z - self.center) / half_w
            yn = (self.near * y / z - 0.5 * (self.top + self.bottom)) / half_h
        uv = np.column_stack([(xn + 1) * 0.5 * W, (1 - yn) * 0.5 * H])
        uv[z <= 0] = np.nan
        return uv


def _add_overlay(scn: mujoco.MjvScene, ov: Overlay) -> int:
    """Append the overlay's geoms to ``scn``; returns how many were added."""
    m, d = ov.model, ov.data
    off = np.asarray(ov.offset, float)
    n = 0
    for g in ov.geoms:
        g = int(g)
        if int(m.geom_type[g]) not in _PRIMITIVES:
            continue
        if scn.ngeom >= scn.maxgeom:
            raise RuntimeError("the scene is full (maxgeom); render fewer overlays")
        rgba = np.array(ov.rgba.get(g, m.geom_rgba[g]), dtype=np.float32)
        if ov.alpha is not None and g not in ov.rgba:
            rgba[3] = ov.alpha
        geom = scn.geoms[scn.ngeom]
        mujoco.mjv_initGeom(geom, int(m.geom_type[g]), m.geom_size[g].astype(float),
                            d.geom_xpos[g] + off, d.geom_xmat[g].astype(float), rgba)
        geom.objtype = int(mujoco.mjtObj.mjOBJ_UNKNOWN)  # (type, id) unique in the scene
        geom.objid = scn.ngeom
        geom.category = int(mujoco.mjtCatBit.mjCAT_STATIC)
        geom.segid = scn.ngeom
        geom.transparent = int(rgba[3] < 1.0)
        geom.castshadow = int(rgba[3] >= 1.0)
        scn.ngeom += 1
        n += 1
    return n


def _extra_geom(scn: mujoco.MjvScene, gtype, size, pos, rgba, mat=None) -> None:
    """Append one primitive (e.g. an area marking) to ``scn``."""
    geom = scn.geoms[scn.ngeom]
    mat = np.eye(3).ravel() if mat is None else np.asarray(mat, float).ravel()
    rgba = np.asarray(rgba, np.float32)
    mujoco.mjv_initGeom(geom, int(gtype), np.asarray(size, float), np.asarray(pos, float), mat,
                        rgba)
    geom.objtype = int(mujoco.mjtObj.mjOBJ_UNKNOWN)
    geom.objid = scn.ngeom
    geom.category = int(mujoco.mjtCatBit.mjCAT_DECOR)
    geom.segid = scn.ngeom
    geom.transparent = int(rgba[3] < 1.0)
    geom.castshadow = 0
    scn.ngeom += 1


def _paint_void(r: mujoco.Renderer, scn: mujoco.MjvScene, image: np.ndarray) -> np.ndarray:
    """Replace the black void of ``image`` by the :data:`SKY` gradient.

    Two segmentation passes find the void: with every geom (pixels where nothing is drawn) and
    without the translucent ones (pixels where only translucent geoms lie in front of the void).
    The first get the sky; the second, drawn over black, get the sky added behind them with the
    weight ``1 - alpha`` of the translucent geom in front (the front one only)."""
    height = image.shape[0]
    r.enable_segmentation_rendering()
    try:
        seg_all = r.render()
        glass = [i for i in range(scn.ngeom) if scn.geoms[i].transparent]
        for i in glass:
            scn.geoms[i].pos[2] += 1e4  # out of sight for the second pass
        void_opaque = r.render()[..., 0] < 0 if glass else seg_all[..., 0] < 0
        for i in glass:
            scn.geoms[i].pos[2] -= 1e4
    finally:
        r.disable_segmentation_rendering()
    void_all = seg_all[..., 0] < 0
    s = np.linspace(0.0, 1.0, height)[:, None]
    sky = ((1 - s) * SKY[0] + s * SKY[1]) * 255.0
    sky = np.broadcast_to(sky[:, None, :], image.shape)
    out = image.copy()
    out[void_all] = sky[void_all].astype(np.uint8)
    behind = void_opaque & ~void_all
    if behind.any():
        alpha = {(int(scn.geoms[i].objtype), int(scn.geoms[i].objid)): float(scn.geoms[i].rgba[3])
                 for i in glass}
        ids = seg_all[behind]
        a = np.array([alpha.get((int(t), int(o)), 0.5) for o, t in ids])
        mixed = image[behind].astype(float) + (1.0 - a)[:, None] * sky[behind]
        out[behind] = np.clip(mixed, 0, 255).astype(np.uint8)
    return out


def render_scene(model: mujoco.MjModel, data: mujoco.MjData, camera: str | View, *,
                 width: int = 480, height: int = 360, hide: np.ndarray | None = None,
                 rgba: dict | None = None, overlays: Sequence[Overlay] = (),
                 extra: Sequence[dict] = (), background: bool = True) -> Shot:
    """Render ``data`` of ``model`` from a named camera or a :class:`View`.

    ``hide``: boolean mask over the model's geoms not to draw; ``rgba``: geom id -> colour
    override (e.g. translucent); ``overlays``: geoms of other scenes to add; ``extra``: further
    primitives as ``dict(gtype=, size=, pos=, rgba=)``; ``background``: replace the black void
    by :data:`SKY`. The model's colours, groups and headlight are restored afterwards.
    """
    t0 = time.perf_counter()
    if model.vis.global_.offwidth < width or model.vis.global_.offheight < height:
        raise ValueError(f"{width}x{height} exceeds the model's offscreen buffer "
                         f"({model.vis.global_.offwidth}x{model.vis.global_.offheight})")
    saved_group = model.geom_group.copy()
    saved_rgba = model.geom_rgba.copy()
    saved_light = (model.vis.headlight.ambient.copy(), model.vis.headlight.diffuse.copy())
    r = mujoco.Renderer(model, height=height, width=width)
    try:
        if hide is not None:
            model.geom_group[np.asarray(hide, bool)] = _HIDDEN_GROUP
        for g, c in (rgba or {}).items():
            model.geom_rgba[int(g)] = c
        model.vis.headlight.ambient[:] = HEADLIGHT["ambient"]
        model.vis.headlight.diffuse[:] = HEADLIGHT["diffuse"]
        opt = mujoco.MjvOption()
        opt.geomgroup[_HIDDEN_GROUP] = 0
        mujoco.mj_forward(model, data)
        cam = camera.camera() if isinstance(camera, View) else camera
        if isinstance(cam, str) and mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_CAMERA,
                                                      cam) < 0:
            raise ValueError(f"no camera {cam!r} in the model")
        r.update_scene(data, camera=cam, scene_option=opt)
        scn = r.scene
        for ov in overlays:
            _add_overlay(scn, ov)
        for e in extra:
            _extra_geom(scn, e["gtype"], e["size"], e["pos"], e["rgba"], e.get("mat"))
        image = r.render().copy()
        if background:
            image = _paint_void(r, scn, image)
        gl = mujoco.mjv_averageCamera(scn.camera[0], scn.camera[1])  # mono = the eyes' mean
        shot = Shot(image, np.array(gl.pos), np.array(gl.forward), np.array(gl.up),
                    float(gl.frustum_near), float(gl.frustum_top), float(gl.frustum_bottom),
                    float(gl.frustum_center))
    finally:
        r.close()
        model.geom_group[:] = saved_group
        model.geom_rgba[:] = saved_rgba
        model.vis.headlight.ambient[:] = saved_light[0]
        model.vis.headlight.diffuse[:] = saved_light[1]
    shot.seconds = time.perf_counter() - t0
    return shot


def robot_geoms(task: Task, keep: Sequence[str] = ()) -> np.ndarray:
    """Mask of the robot's geoms (incl. parts held in the hand), except bodies in ``keep``."""
    m = task.model
    bodies = task.robot_body_mask().copy()
    for name in keep:
        bodies[m.body(name).id] = False
    return bodies[m.geom_bodyid]


def _body_geoms(task: Task, bodies: Sequence[str]) -> np.ndarray:
    m = task.model
    ids = [m.body(b).id for b in bodies]
    return np.flatnonzero(np.isin(m.geom_bodyid, ids))


def _named_geoms(task: Task, prefixes: Sequence[str]) -> list[int]:
    m = task.model
    return [g for g in range(m.ngeom) if any(m.geom(g).name.startswith(p) for p in prefixes)]


def task_overlay(task: Task, bodies: Sequence[str] | None = None,
                 offset: Sequence[float] = (0.0, 0.0, 0.0), **kw) -> Overlay:
    """The geoms of ``bodies`` of ``task`` (default: every body that is neither the world nor
    the robot, i.e. the scene's fixtures and free parts) as an :class:`Overlay`."""
    m = task.model
    if bodies is None:
        robot = task.robot_body_mask()
        bodies = [m.body(b).name for b in range(1, m.nbody) if not robot[b]]
    return Overlay(m, task.data, _body_geoms(task, bodies), offset, **kw)


def _near_side(center: Sequence[float], view: View, r: float, dz: float = 0.0) -> np.ndarray:
    """The point at horizontal distance ``r`` from ``center`` on the side facing the camera of
    ``view`` (so that a label's anchor is visible), raised by ``dz``."""
    a = math.radians(view.azimuth)
    toward = -np.array([math.cos(a), math.sin(a), 0.0])
    return np.asarray(center, float) + r * toward + [0.0, 0.0, dz]


def _fixture_point(task: Task, xyz: Sequence[float]) -> np.ndarray:
    """World position of a point given in the task's fixture frame."""
    return pose_mul(task.fixture_pose, pose_from(xyz))[:3]


# ------------------------------------------------------------------------------------------
# Fig. 1
# ------------------------------------------------------------------------------------------
class _Stop(Exception):
    """Raised by the post-step hook at the chosen moment (stops the oracle's execution)."""


@dataclass
class SkillShot:
    """One tile of Fig. 1: the rendered moment of one skill and what was measured then."""

    skill: str
    seed: int
    image: np.ndarray
    t: float  #: time of the moment from the skill's start [s]
    T: float  #: the skill's duration [s]
    stage: str  #: the oracle's stage at that moment
    stages: list[tuple[str, float, float]]  #: the oracle's stages (label, start, end) [s]
    force: float  #: wrist force magnitude at that moment [N] (what the F/T sensor reads)
    why: str
    sim_seconds: float  #: wall time of building the scene and simulating up to the moment
    render_seconds: float


def skill_shot(skill: str, seed: int = 0, width: int = 480, height: int = 360,
               moment: Moment | None = None) -> SkillShot:
    """Run ``skill``'s oracle in trial ``seed`` up to its moment (:data:`MOMENTS`) and render
    the ``closeup`` camera."""
    moment = MOMENTS[skill] if moment is None else moment
    t0 = time.perf_counter()
    task = make(skill, seed)
    segments = plan(task)
    t_stop, _ = _moment_time(segments, moment)
    stages = _stages(segments)
    world = task.world
    start = world.time

    def stop(w) -> None:
        if w.time - start >= t_stop - 0.5 * w.dt:
            raise _Stop

    world.post_hooks.append(stop)
    try:
        execute(task, segments, record=Recording(t_start=start))
    except _Stop:
        pass
    finally:
        world.post_hooks.remove(stop)
    t = world.time - start
    force = float(np.linalg.norm(world.observe().wrench[:3]))
    stage = next(lab for lab, a, b in stages if a - 1e-9 <= t <= b + 1e-9)
    t1 = time.perf_counter()
    shot = render_scene(task.model, task.data, "closeup", width=width, height=height)
    return SkillShot(skill, int(seed), shot.image, t, task.T, stage, stages, force, moment.why,
                     t1 - t0, shot.seconds)


def skill_shots(seed: int = 0, skills: Sequence[str] = SKILLS, width: int = 480,
                height: int = 360) -> list[SkillShot]:
    """:func:`skill_shot` for every skill (trial ``seed`` of each)."""
    return [skill_shot(s, seed, width, height) for s in skills]


#: Colours of the stage timeline (by stage label of the oracle).
STAGE_COLORS = {
    "approach": "#c6dbef", "grasp": "#fdd0a2", "lift": "#c7e9c0", "slide": "#fdae6b",
    "push": "#fb6a4a", "wiggle": "#9e9ac8", "attach": "#9ecae1", "twist": "#bcbddc",
    "press": "#fb6a4a", "release": "#d9d9d9", "transition": "#fdd0a2", "retreat": "#c6dbef",
}


def _timeline(ax, shot: SkillShot) -> dict[str, str]:
    """The skill's stages as coloured boxes over [0, T] with the moment marked; returns the
    abbreviations used for names that do not fit their box (abbreviation -> name)."""
    fig = ax.figure
    ax.set_xlim(0, shot.T)
    ax.set_ylim(0, 1)
    ax.set_yticks([])
    ax.tick_params(axis="x", labelsize=7, length=2, pad=1)
    for side in ("top", "right", "left"):
        ax.spines[side].set_visible(False)
    renderer = fig.canvas.get_renderer()
    short: dict[str, str] = {}
    for label, a, b in shot.stages:
        current = a - 1e-9 <= shot.t <= b + 1e-9
        ax.axvspan(a, b, color=STAGE_COLORS.get(label, "#dddddd"), ec="white", lw=1.0)
        txt = ax.text(0.5 * (a + b), 0.5, label, ha="center", va="center", fontsize=7.5,
                      fontweight="bold" if current else "normal")
        bb = txt.get_window_extent(renderer)
        span = ax.transData.transform([(b, 0)])[0, 0] - ax.transData.transform([(a, 0)])[0, 0]
        if bb.width > 0.95 * span:
            txt.set_text(label[:3] + ".")
            short[label[:3] + "."] = label
            if txt.get_window_extent(renderer).width > 0.95 * span:
                txt.set_text("")
    # the moment: a triangle above the bar and ticks (not across the stage's name)
    ax.plot([shot.t], [1.0], marker="v", color="black", ms=6, clip_on=False)
    ax.plot([shot.t, shot.t], [0.8, 1.0], color="black", lw=1.4)
    ax.plot([shot.t, shot.t], [0.0, 0.2], color="black", lw=1.4)
    return short


def fig1_skills(shots: Sequence[SkillShot], ncols: int = 2):
    """The Fig. 1 grid: one tile per skill (image, title, stage timeline, what is seen);
    the last free cell (if any) holds the legend."""
    n = len(shots)
    nrows = math.ceil((n + 1) / ncols) if n % ncols == 0 else math.ceil(n / ncols)
    h, w = shots[0].image.shape[:2]
    tile_w = 3.5  # inches: a 2-column figure is ~7 in, shown about 1:1 in the book's column
    tile_h = tile_w * h / w
    fig = plt.figure(figsize=(ncols * tile_w + 0.2, nrows * (tile_h + 0.8)), dpi=140)
    outer = fig.add_gridspec(nrows, ncols, wspace=0.06, hspace=0.2, left=0.02, right=0.98,
                             top=0.985, bottom=0.02)
    fig.canvas.draw()
    short: dict[str, str] = {}
    for i, shot in enumerate(shots):
        cell = outer[i // ncols, i % ncols].subgridspec(2, 1, height_ratios=[tile_h, 0.22],
                                                        hspace=0.04)
        ax = fig.add_subplot(cell[0])
        ax.imshow(shot.image)
        ax.set_xticks([])
        ax.set_yticks([])
        tag = "  (forceful, Table II)" if shot.skill in FORCEFUL_SKILLS else ""
        ax.set_title(f"{i + 1}. {shot.skill}{tag}", fontsize=9.5, fontweight="bold", loc="left",
                     pad=4)
        ax.text(0.01, 0.02, f"t = {shot.t:.2f} s of {shot.T:.1f} s   |f| = {shot.force:.1f} N",
                transform=ax.transAxes, fontsize=8, va="bottom", ha="left",
                bbox=dict(boxstyle="round,pad=0.25", fc="white", ec="0.6", alpha=0.9))
        ax.text(0.99, 0.02, f"seed {shot.seed}", transform=ax.transAxes, fontsize=7,
                va="bottom", ha="right", color="0.25",
                bbox=dict(boxstyle="round,pad=0.2", fc="white", ec="none", alpha=0.7))
        tl = fig.add_subplot(cell[1])
        short |= _timeline(tl, shot)
        tl.set_xlabel(shot.why, fontsize=8, labelpad=2)
    if n % ncols:
        ax = fig.add_subplot(outer[n // ncols, n % ncols])
        ax.axis("off")
        lines = [
            "How to read a tile",
            "",
            "image: the skill's close-up camera, the oracle",
            "stopped at the moment named under the bar.",
            "",
            "bar: the oracle's stages over the skill's",
            "duration T (Table I); the black marks point",
            "at the moment shown, its stage in bold.",
            "",
            "|f|: wrist F/T force at that moment (includes",
            "the weight of a part lifted from its holder).",
        ]
        if short:
            lines += ["", "abbreviated: " + ", ".join(f"{k} {v}" for k, v in
                                                      sorted(short.items()))]
        ax.text(0.04, 0.95, "\n".join(lines), transform=ax.transAxes, va="top", ha="left",
                fontsize=8.5, family="sans-serif", linespacing=1.35,
                bbox=dict(boxstyle="round,pad=0.6", fc="#f6f6f6", ec="0.7"))
    return fig


def fig1_caption(shots: Sequence[SkillShot]) -> str:
    """Caption of Fig. 1 (Markdown) with the trials' seeds and the moments shown."""
    seeds = sorted({s.seed for s in shots})
    moments = "; ".join(f"{s.skill}: {s.stage} at {s.t:.2f} s" for s in shots)
    return (f"**Fig. 1 (simulated).** The skills of the E-bike motor assembly, each rendered at a "
            f"moment of its oracle execution ({moments}). Trial seed(s): "
            f"{', '.join(map(str, seeds))}; renders {shots[0].image.shape[1]}x"
            f"{shots[0].image.shape[0]} px, MuJoCo offscreen (EGL).")


def fig1_values(shots: Sequence[SkillShot]) -> dict:
    """The numbers the Fig. 1 page's text quotes: the mechanisms' forces and tolerances
    (:mod:`lfd.sim.tasks.params`) and the wrist force of the press_pcb and insert_shaft tiles."""
    return {"click": P.SHAFT_CLICK_FORCE, "clear_mm": 2e3 * (P.HOLE_RADIUS - P.SHAFT_RADIUS),
            "latch": P.MOUNT_LATCH_FORCE,
            "play_mm": 0.5e3 * (P.TUNNEL_WIDTH - P.GEAR_KEY_SIZE[0]),
            "washer": P.PEG_LATCH_FORCE, "attach_mm": 1e3 * P.PEG_ATTACH_TOL,
            "pin": P.PCB_PIN_FORCE, "damage": P.PCB_DAMAGE_FORCE,
            "site_mm": 1e3 * P.PCB_SITE_TOL, "gear_kg": P.GEAR_MASS,
            "press_f": shots[SKILLS.index("press_pcb")].force,
            "push_f": shots[SKILLS.index("insert_shaft")].force}


# ------------------------------------------------------------------------------------------
# Fig. 4
# ------------------------------------------------------------------------------------------
#: Where the overview places the scenes that share a spot in the simulation [m, world frame].
WORKCELL_OFFSETS: dict[str, tuple[float, float, float]] = {
    "mount_gear": (0.0, 0.0, 0.0),      # the casing stays in the assembly area
    "press_pcb": (0.0, -0.21, 0.0),     # the PCB base beside the casing
    "pick_shaft": (0.115, -0.03, 0.0),  # shaft rack and peg holder beside the gear
    "pick_peg": (0.115, 0.07, 0.0),
}


@dataclass
class Label:
    """A label of a panel: ``text`` pointing at world point ``at``, placed ``dx, dy`` pixels
    away from the point's projection (image pixels: x right, y down)."""

    text: str
    at: np.ndarray
    dx: float
    dy: float


@dataclass
class Panel:
    """One image of Fig. 4 with its labels (projected to pixels)."""

    title: str
    shot: Shot
    labels: list[Label]

    def label_pixels(self) -> list[tuple[str, np.ndarray, np.ndarray]]:
        out = []
        for lab in self.labels:
            uv = self.shot.project(lab.at)[0]
            if np.isfinite(uv).all():
                out.append((lab.text, uv, uv + np.array([lab.dx, lab.dy])))
        return out


def _run(task: Task) -> None:
    execute(task, plan(task))


def _cm(v: float) -> str:
    return f"{100 * v:.3g}"


def workcell_panels(seed: int = 0, overview_size: tuple[int, int] = (960, 540),
                    closeup_size: tuple[int, int] = (480, 360)) -> dict[str, Panel]:
    """The five images of Fig. 4 (trial ``seed`` of every scene):

    ``overview`` (the composed cell, see the module docstring), ``motor`` (the motor top after
    ``slide_peg``: casing, mounted gear, inserted shaft, peg), ``hole`` (inside the casing after
    ``insert_shaft``, casing translucent: hole, chamfer, click plunger), ``tunnel`` (the casing top
    of ``mount_gear``: tunnel and seat latch) and ``pins`` (``press_pcb``'s base with the board
    translucent: pins, standoffs, press sites). Each panel's ``shot.seconds`` is its render time.
    """
    tasks = {s: make(s, seed) for s in ("grasp_gear", "mount_gear", "press_pcb", "pick_shaft",
                                        "pick_peg")}
    W, H = overview_size
    cw, ch = closeup_size
    panels: dict[str, Panel] = {}

    # -- (a) overview: the cell composed from the scenes --------------------------------------
    base = tasks["grasp_gear"]
    overlays = [task_overlay(tasks[s], offset=off) for s, off in WORKCELL_OFFSETS.items()]
    gear_xy = base.part_rest[:2]
    asm = np.array(P.ASSEMBLY_XY)
    pcb_c = asm + np.array(WORKCELL_OFFSETS["press_pcb"][:2])
    hx, hy = 0.5 * P.MOTOR_BASE_SIZE[0] + 0.03, 0.5 * P.MOTOR_BASE_SIZE[1] + 0.03
    a_lo = np.array([asm[0] - hx, pcb_c[1] - hy])
    a_hi = np.array([asm[0] + hx, asm[1] + hy])
    loads = [gear_xy] + [np.array(P.LOADING_XY) + WORKCELL_OFFSETS[s][:2]
                         for s in ("pick_shaft", "pick_peg")]
    l_lo = np.min(loads, axis=0) - [P.GEAR_RADIUS + 0.02, P.GEAR_RADIUS + 0.02]
    l_hi = np.max(loads, axis=0) + [0.05, 0.05]
    extra = []
    for lo, hi, rgba in ((a_lo, a_hi, (0.25, 0.45, 0.85, 0.35)),
                         (l_lo, l_hi, (0.2, 0.7, 0.3, 0.35))):
        c, half = 0.5 * (lo + hi), 0.5 * (hi - lo)
        extra.append(dict(gtype=mujoco.mjtGeom.mjGEOM_BOX, size=(half[0], half[1], 0.0006),
                          pos=(c[0], c[1], 0.0007), rgba=rgba))
    view = View(lookat=(0.45, 0.04, 0.22), distance=1.3, azimuth=-150.0, elevation=-24.0)
    shot = render_scene(base.model, base.data, view, width=W, height=H, overlays=overlays,
                        extra=extra)
    pcb = tasks["press_pcb"]
    off_p = np.array(WORKCELL_OFFSETS["press_pcb"])
    off_s = np.array(WORKCELL_OFFSETS["pick_shaft"])
    off_g = np.array(WORKCELL_OFFSETS["pick_peg"])
    casing = tasks["mount_gear"]
    labels = [
        Label("assembly area", np.array([a_hi[0] - 0.03, a_lo[1], 0.0]), -40, 75),
        Label("loading area", np.array([l_hi[0], 0.5 * (l_lo[1] + l_hi[1]), 0.0]), 90, 40),
        Label("motor casing\n(mount_gear, insert_shaft, slide_peg)",
              _fixture_point(casing, (0.0, -0.5 * P.MOTOR_BASE_SIZE[1], P.CASING_TOP)),
              -60, -150),
        Label("PCB on its pins\n(press_pcb)",
              _fixture_point(pcb, (0.0, -0.02, P.PCB_BASE_TOP)) + off_p, -110, -40),
        Label("gear (grasp_gear)", base.part_rest[:3] + [0, P.GEAR_RADIUS, 0.01], 150, -50),
        Label("shaft (pick_shaft)", tasks["pick_shaft"].part_rest[:3] + off_s
              + [0, 0, 0.10], -110, 95),
        Label("peg (pick_peg)", tasks["pick_peg"].part_rest[:3] + off_g + [0, 0, 0.07],
              110, 25),
        Label("Panda, wrist F/T sensor, gripper",
              base.world.observe().tcp_pose[:3] + [0, 0, 0.11], 150, -110),
    ]
    panels["overview"] = Panel("(a) the workcell: assembly area and loading area", shot,
                               labels)

    # -- (b) the motor after slide_peg: casing, gear, shaft, peg ------------------------------
    sp = make("slide_peg", seed)
    _run(sp)
    target = _fixture_point(sp, (0, 0, P.CASING_TOP + 0.045))
    view = View(tuple(target), 0.34, -140.0, -26.0)

    m = sp.model
    peg_glass = {g: (*m.geom_rgba[g][:3], 0.4) for g in _named_geoms(sp, ("peg_",))}
    shot = render_scene(m, sp.data, view, width=cw, height=ch,
                        hide=robot_geoms(sp, keep=("peg",)), rgba=peg_glass)
    labels = [
        Label(f"casing {_cm(P.MOTOR_BASE_SIZE[0])} x {_cm(P.MOTOR_BASE_SIZE[1])} cm",
              _fixture_point(sp, (0.5 * P.MOTOR_BASE_SIZE[0], 0.0, 0.5 * P.CASING_TOP)),
              -80, 70),
        Label(f"gear {_cm(2 * P.GEAR_RADIUS)} cm", _near_side(
            _fixture_point(sp, (0, 0, P.CASING_TOP + 0.012)), view, P.GEAR_RADIUS), 70, 45),
        Label(f"shaft {_cm(2 * P.SHAFT_RADIUS)} cm with {P.PEG_N_KEYS} teeth (ribs)",
              _fixture_point(sp, (0, 0, 0.5 * (SHAFT_TOP + RIB_TOP))), -90, -40),
        Label(f"peg {_cm(2 * P.PEG_OUTER_RADIUS)} x {_cm(P.PEG_LENGTH)} cm (translucent)",
              _fixture_point(sp, (P.PEG_OUTER_RADIUS, 0, RIB_TOP - 0.01)), 110, -15),
    ]
    panels["motor"] = Panel("(b) the motor after slide_peg (robot hidden)", shot, labels)

    # -- (c) inside the casing after insert_shaft: hole, chamfer, plunger ---------------------
    ins = make("insert_shaft", seed)
    _run(ins)
    m = ins.model
    opacity = {"casing_": 0.16, "hole_wall": 0.08, "hole_collar": 0.08}
    see_through = {g: (*m.geom_rgba[g][:3], a) for prefix, a in opacity.items()
                   for g in _named_geoms(ins, (prefix,))}
    target = _fixture_point(ins, (0, 0, P.CASING_TOP - 0.03))
    view = View(tuple(target), 0.24, -130.0, -9.0)
    shot = render_scene(m, ins.data, view, width=cw, height=ch,
                        hide=robot_geoms(ins, keep=("shaft",)), rgba=see_through)
    bottom = P.CASING_TOP - P.HOLE_DEPTH
    labels = [
        Label(f"hole {2e3 * P.HOLE_RADIUS:.0f} mm for the {2e3 * P.SHAFT_RADIUS:.0f} mm shaft",
              _fixture_point(ins, (0.0, -P.HOLE_RADIUS, P.CASING_TOP - 0.02)), -150, 30),
        Label(f"{1e3 * P.HOLE_CHAMFER:.0f} mm chamfer",
              _fixture_point(ins, (0.0, -P.HOLE_RADIUS - P.HOLE_CHAMFER, P.CASING_TOP)),
              -150, -45),
        Label(f"click plunger: {P.SHAFT_CLICK_FORCE:.0f} N breakaway",
              _fixture_point(ins, (0.0, -0.006, bottom - 0.003)), 40, 60),
        Label("mounted gear", _near_side(_fixture_point(ins, (0, 0, P.CASING_TOP + 0.02)),
                                         view, P.GEAR_RADIUS), 60, -50),
    ]
    panels["hole"] = Panel("(c) inside the casing after insert_shaft (translucent)", shot,
                           labels)

    # -- (d) the casing top of mount_gear: tunnel and seat latch ------------------------------
    mg = tasks["mount_gear"]
    target = _fixture_point(mg, (P.GEAR_KEY_X * 0.5, -0.01, P.CASING_TOP))
    view = View(tuple(target), 0.24, -125.0, -42.0)
    shot = render_scene(mg.model, mg.data, view, width=cw, height=ch, hide=robot_geoms(mg))
    labels = [
        Label(f"tunnel {1e3 * P.TUNNEL_WIDTH:.0f} mm wide (key {1e3 * P.GEAR_KEY_SIZE[0]:.0f} mm)",
              _fixture_point(mg, (P.GEAR_KEY_X, P.TUNNEL_ENTRY_Y, P.CASING_TOP)), -150, 70),
        Label(f"seat latch: {P.MOUNT_LATCH_FORCE:.0f} N", _fixture_point(
            mg, (P.GEAR_KEY_X, 0.0, P.CASING_TOP - P.TUNNEL_DEPTH)), 60, -60),
    ]
    panels["tunnel"] = Panel("(d) casing top for mount_gear (robot hidden)", shot, labels)

    # -- (e) the PCB base: pins under the board ------------------------------------------------
    m = pcb.model
    board = {g: (*m.geom_rgba[g][:3], 0.45) for g in _named_geoms(pcb, ("pcb_a_board",
                                                                        "pcb_b_board"))}
    target = _fixture_point(pcb, (0.0, 0.0, P.PCB_BASE_TOP))
    view = View(tuple(target), 0.36, -118.0, -38.0)
    shot = render_scene(m, pcb.data, view, width=cw, height=ch, hide=robot_geoms(pcb),
                        rgba=board)
    top = P.PCB_BASE_TOP + P.PCB_STANDOFF
    pins = P.PCB_PINS
    labels = [
        Label(f"pins 1, 2 ({P.PCB_PIN_FORCE:.0f} N each); press site 1 between them",
              _fixture_point(pcb, (pins[1][0], pins[1][1], top)), 30, -70),
        Label("pin 3 = press site 2", _fixture_point(pcb, (pins[2][0], pins[2][1], top)),
              -30, 75),
        Label(f"PCB {_cm(P.PCB_SIZE[0])} x {_cm(P.PCB_SIZE[1])} cm (translucent)",
              _fixture_point(pcb, (0.0, -0.5 * P.PCB_SIZE[1], top + P.PCB_TRAVEL)), 60, 80),
    ]
    panels["pins"] = Panel("(e) PCB base for press_pcb (board translucent)", shot, labels)
    return panels


def _draw_panel(ax, panel: Panel, fontsize: float = 9) -> list:
    """Draw a panel's image and labels; returns the label annotations (see :func:`_fit`)."""
    img = panel.shot.image
    H, W = img.shape[:2]
    ax.imshow(img)
    ax.set_xlim(0, W)
    ax.set_ylim(H, 0)
    ax.set_xticks([])
    ax.set_yticks([])
    ax.set_title(panel.title, fontsize=fontsize + 1.5, loc="left", pad=3)
    anns = []
    for text, uv, txy in panel.label_pixels():
        ha = "right" if txy[0] < uv[0] else "left"
        anns.append(ax.annotate(
            text, xy=uv, xytext=txy, fontsize=fontsize, ha=ha, va="center",
            arrowprops=dict(arrowstyle="-", color="0.1", lw=1.0, shrinkA=0, shrinkB=1),
            bbox=dict(boxstyle="round,pad=0.25", fc="white", ec="0.4", alpha=0.9),
            annotation_clip=False))
        ax.plot(*uv, "o", ms=3.5, color="black", mec="white", mew=0.8)
    return anns


def _fit(fig, placed: list[tuple]) -> None:
    """Move labels whose box sticks out of their image back inside it (after one draw)."""
    fig.canvas.draw()
    renderer = fig.canvas.get_renderer()
    for ax, ann in placed:
        box = ann.get_bbox_patch().get_window_extent(renderer)
        frame = ax.get_window_extent(renderer)
        pad = 3.0
        sx = max(0.0, frame.x0 + pad - box.x0) - max(0.0, box.x1 - (frame.x1 - pad))
        sy = max(0.0, frame.y0 + pad - box.y0) - max(0.0, box.y1 - (frame.y1 - pad))
        if sx or sy:
            x0, x1 = ax.get_xlim()
            y0, y1 = ax.get_ylim()
            kx = (x1 - x0) / frame.width
            ky = (y1 - y0) / frame.height
            x, y = ann.get_position()
            ann.set_position((x + sx * kx, y + sy * ky))


def fig4_workcell(panels: dict[str, Panel]):
    """The Fig. 4 layout: the overview on top, the four close-ups in a 2 x 2 grid below."""
    ov = panels["overview"].shot.image
    cu = panels["motor"].shot.image
    width = 7.2  # inches: shown about 1:1 in the book's column
    ov_h = width * ov.shape[0] / ov.shape[1]
    cu_h = 0.5 * width * cu.shape[0] / cu.shape[1]
    fig = plt.figure(figsize=(width, ov_h + 2 * cu_h + 0.75), dpi=140)
    gs = fig.add_gridspec(3, 2, height_ratios=[ov_h, cu_h, cu_h], hspace=0.12, wspace=0.04,
                          left=0.01, right=0.99, top=0.975, bottom=0.01)
    placed = []
    ax = fig.add_subplot(gs[0, :])
    placed += [(ax, a) for a in _draw_panel(ax, panels["overview"], fontsize=8)]
    for k, key in enumerate(("motor", "hole", "tunnel", "pins")):
        ax = fig.add_subplot(gs[1 + k // 2, k % 2])
        placed += [(ax, a) for a in _draw_panel(ax, panels[key], fontsize=7.5)]
    _fit(fig, placed)
    return fig


def fig4_caption(panels: dict[str, Panel], seed: int = 0) -> str:
    """Caption of Fig. 4 (Markdown) with the seed and the render sizes."""
    sizes = {k: f"{p.shot.size[0]}x{p.shot.size[1]}" for k, p in panels.items()}
    return (f"**Fig. 4 (simulated).** (a) The workcell composed from the skills' scenes (trial "
            f"seed {seed} of each), with the assembly area (blue) and the loading area (green); "
            f"(b)-(e) close-ups of the motor's internals (seed {seed}): (b), (c) at the end of "
            f"oracle runs, (d), (e) at the start of a trial."
            f" Renders: overview {sizes['overview']} px, close-ups {sizes['motor']} px, MuJoCo "
            f"offscreen (EGL).")


# ------------------------------------------------------------------------------------------
# Tables for the pages (numbers read from lfd.sim.tasks.params)
# ------------------------------------------------------------------------------------------
def _fmt_cm(dims) -> str:
    return "\u00d7".join(f"{100 * d:.3g}" for d in dims)


def part_sizes():
    """Part sizes, paper (Sec. VI-A) vs simulation (:mod:`lfd.sim.tasks.params`) [cm]."""
    ours = {
        "motor": ((*P.MOTOR_BASE_SIZE, P.CASING_TOP),
                  "casing footprint x top-face height (shaft and peg stick out above)"),
        "PCB": (P.PCB_SIZE, "two rigid halves on press-fit joints"),
        "spur gear": ((2 * P.GEAR_RADIUS, 2 * P.GEAR_RADIUS, P.GEAR_HEIGHT),
                      f"disc {100 * P.GEAR_DISC_HEIGHT:.3g} cm + hub; key "
                      f"{_fmt_cm(P.GEAR_KEY_SIZE)} cm below"),
        "drive shaft": ((2 * P.SHAFT_RADIUS, 2 * P.SHAFT_RADIUS, P.SHAFT_LENGTH),
                        "capsule (rounded ends)"),
        "peg": ((2 * P.PEG_OUTER_RADIUS, 2 * P.PEG_OUTER_RADIUS, P.PEG_LENGTH),
                f"sleeve: {P.PEG_N_WALL}-gon wall, {P.PEG_N_KEYS} inner keys"),
    }
    rows = []
    for part, paper in PAPER_SIZES_CM.items():
        dims, note = ours[part]
        ours_cm = tuple(100 * d for d in dims)
        match = all(abs(a - b) < 0.051 for a, b in zip(paper, ours_cm))
        rows.append({"part": part, "paper [cm]": "\u00d7".join(f"{v:g}" for v in paper),
                     "simulation [cm]": _fmt_cm(dims), "same": "yes" if match else "no",
                     "simulation detail": note})
    return pd.DataFrame(rows).set_index("part")


def skill_mechanisms():
    """What makes each skill forceful: the paper's words and the simulated mechanism with its
    numbers (from :mod:`lfd.sim.tasks.params`)."""
    clear_mm = 2e3 * (P.HOLE_RADIUS - P.SHAFT_RADIUS)
    play = 0.5e3 * (P.TUNNEL_WIDTH - P.GEAR_KEY_SIZE[0])
    rows = [
        ("grasp_gear", "(pick; not described)",
         f"friction grasp of the {P.GEAR_MASS:.2g} kg gear by its hub: lifted "
         f">= {1e3 * P.LIFT_MIN:.0f} mm, pads >= {P.HOLD_MIN_FORCE:g} N"),
        ("mount_gear", "metal bottom follows a tunnel on the casing, light push to secure",
         f"key {1e3 * P.GEAR_KEY_SIZE[0]:.0f} mm in a {1e3 * P.TUNNEL_WIDTH:.0f} mm tunnel "
         f"({play:.1f} mm play per side), seat latch {P.MOUNT_LATCH_FORCE:g} N"),
        ("pick_shaft", "(pick; not described)",
         f"shaft drawn out of a {1e3 * P.RACK_HOLE_DEPTH:.0f} mm rack hole "
         f"({1e3 * P.RACK_CLEARANCE:.0f} mm clearance)"),
        ("insert_shaft", "tolerance ~1 mm under the gear; pushed with a large force to click",
         f"{clear_mm:.1f} mm diametral clearance, {1e3 * P.HOLE_CHAMFER:.0f} mm chamfer, "
         f"click plunger {P.SHAFT_CLICK_FORCE:g} N"),
        ("pick_peg", "(pick; not described)",
         f"peg drawn out of its holder ring ({1e3 * P.RACK_CLEARANCE:.0f} mm clearance)"),
        ("slide_peg", "attach within 1 mm; small force while twisting compliantly to the teeth",
         f"attach within {1e3 * P.PEG_ATTACH_TOL:g} mm, teeth play "
         f"+-{math.degrees(P.PEG_TEETH_TOL):.0f} deg (teeth angle random within "
         f"+-{math.degrees(P.PEG_TEETH_ANGLE_RANGE):.0f} deg), washer {P.PEG_LATCH_FORCE:g} N"),
        ("press_pcb", "appropriate force (too little: pins loose; too much: damage); "
         "transition < 2 mm",
         f"{len(P.PCB_PINS)} press-fit pins of {P.PCB_PIN_FORCE:g} N, damage above "
         f"{P.PCB_DAMAGE_FORCE:g} N ({1e3 * P.PCB_FORCE_WINDOW:.0f} ms mean), press sites "
         f"within {1e3 * P.PCB_SITE_TOL:g} mm"),
    ]
    return pd.DataFrame(rows, columns=["skill", "paper", "simulation"]).set_index("skill")


def workcell_layout():
    """Where things are in the simulated cell (world frame: robot base at the origin, table top
    at z = 0) and how a trial randomises them (:mod:`lfd.sim.tasks.params`)."""
    tx, ty, tz = sim_world.TABLE_SIZE
    rows = [
        ("robot base (Panda link 0)", "(0, 0) on the table", "fixed"),
        ("table top", f"{100 * tx:.0f} x {100 * ty:.0f} cm, {100 * sim_world.TABLE_HEIGHT:.0f} cm "
         "above the floor", "fixed"),
        ("assembly area (motor casing, PCB base)",
         f"({100 * P.ASSEMBLY_XY[0]:.0f}, {100 * P.ASSEMBLY_XY[1]:.0f}) cm",
         f"+-{1e3 * P.JITTER_FIXTURE_XY:.0f} mm, +-{math.degrees(P.JITTER_FIXTURE_YAW):.0f} deg"),
        ("loading area (gear, shaft, peg holders)",
         f"({100 * P.LOADING_XY[0]:.0f}, {100 * P.LOADING_XY[1]:.0f}) cm",
         f"+-{1e3 * P.JITTER_PART_XY:.0f} mm, +-{math.degrees(P.JITTER_PART_YAW):.0f} deg"),
        ("part in the hand (forceful skills)", "rigidly held, known load",
         f"+-{1e3 * P.JITTER_GRASP_XY:.1f} mm, +-{math.degrees(P.JITTER_GRASP_YAW):.0f} deg"),
        ("robot start pose", "above the skill's first contact",
         f"+-{1e3 * P.JITTER_START_XY:.0f} mm, +-{math.degrees(P.JITTER_START_YAW):.0f} deg"),
    ]
    return pd.DataFrame(rows, columns=["what", "where", "per-trial randomisation"]).set_index(
        "what")


def stage_table(shots: Sequence[SkillShot]):
    """Stages per skill: the paper's names and the oracle's, with the moment shown in Fig. 1."""
    rows = []
    for s in shots:
        rows.append({"skill": s.skill, "T [s]": f"{s.T:g}",
                     "paper stages": ", ".join(PAPER_STAGES[s.skill]) or "(not described)",
                     "oracle stages": ", ".join(lab for lab, _, _ in s.stages),
                     "shown": f"{s.stage} at {s.t:.2f} s"})
    return pd.DataFrame(rows).set_index("skill")


def save_figures(out_dir: str, seed: int = 0) -> dict[str, str]:
    """Write ``fig1_skills.png`` and ``fig4_workcell.png`` (and their captions as ``.txt``)
    into ``out_dir``; returns the paths."""
    matplotlib.use("Agg")

    os.makedirs(out_dir, exist_ok=True)
    out = {}
    shots = skill_shots(seed)
    fig = fig1_skills(shots)
    out["fig1"] = os.path.join(out_dir, "fig1_skills.png")
    fig.savefig(out["fig1"])
    plt.close(fig)
    with open(os.path.join(out_dir, "fig1_skills.txt"), "w") as fh:
        fh.write(fig1_caption(shots) + "\n")
    panels = workcell_panels(seed)
    fig = fig4_workcell(panels)
    out["fig4"] = os.path.join(out_dir, "fig4_workcell.png")
    fig.savefig(out["fig4"])
    plt.close(fig)
    with open(os.path.join(out_dir, "fig4_workcell.txt"), "w") as fh:
        fh.write(fig4_caption(panels, seed) + "\n")
    return out
