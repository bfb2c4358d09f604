"""The whole assembly in ONE scene: the seven skills chained, each by the learned method.

The paper learns and evaluates each skill of the E-bike motor assembly on its own (Table I,
Sec. VI); its video shows them one after another. Here the seven skills run back to back in a
single MuJoCo scene (:class:`AssemblyScene`: one ``MjSpec`` with every fixture and part), the
robot and the parts carrying their state from skill to skill: the gear that ``grasp_gear``
lifts is the gear ``mount_gear`` slides into the casing's tunnel, the shaft ``insert_shaft``
pushes goes through *that* gear's bore into the casing's hole, the peg ``slide_peg`` slides over
*that* shaft, and ``press_pcb`` presses the board of the PCB station. Each skill is the learned
skill of :func:`lfd.eval.methods.learned_skill` (``"ours"``: attractor TP-HSMM + optimised
stiffness) executed online by :class:`lfd.execution.SkillExecutor` (Alg. 1) for its duration
``T``, then held for ``SETTLE`` and judged by the *skill's own physical check* (the ``check`` of its
:mod:`lfd.sim.tasks` class, evaluated on the combined scene's bodies and joints).

What is the same as in the per-skill scenes (:mod:`lfd.sim.tasks`)
-------------------------------------------------------------------
Parts (sizes, masses, friction draws), the click plunger and hole with its chamfer, the tunnel
and its seat latch, the press-fit PCB segments (built by :meth:`PressPCB.build` itself), the
holders of the loading area (built by the pick skills' own ``build``), the per-part
randomisation (:class:`~lfd.sim.tasks.common.TrialRandom`: part and fixture jitter, friction,
breakaways, teeth angle, sensor noise, start pose), and every check.

What differs, and why (each one is a modelling choice of this chapter)
-----------------------------------------------------------------------
* **Stations.** The per-skill scenes put every part at the same loading spot and every fixture
  at the same assembly spot; here the gear, shaft and peg stand side by side in the loading
  area (:data:`STATIONS`) and the PCB's motor base is a second station beside the casing. The
  skills see these positions through their task frames (Table I); the plans are the learned
  ones, translated and rotated with the frames (the TP-HSMM product is equivariant).
* **One casing** carries the tunnel and seat latch of ``mount_gear`` *and* the hole with the
  click plunger of ``insert_shaft`` (:func:`build_assembly_casing`: the hole's wall is 26 mm
  instead of 31 mm in radius so that it clears the tunnel).
* **The movable gear has a real bore** (:func:`build_bored_gear`: rings of boxes with a 1.5 mm
  chamfer on the hub; in ``grasp_gear``/``mount_gear`` the gear is solid, in ``insert_shaft``
  and ``slide_peg`` the gear is a fixture with a bore) and carries ``slide_peg``'s retaining
  washer (a slider in the bore, inner radius 10 mm instead of 8.6 mm so that the shaft passes).
  The **shaft carries the ribs** (inline teeth) of ``slide_peg`` (there a fixture), at an angle
  drawn per chain like ``slide_peg``'s teeth angle.
* **Grasped parts.** The forceful skills were demonstrated and learned with the part rigidly in
  the hand (a child body of the TCP, known load). In one scene a part cannot change parent, so
  with ``grasp="weld"`` (default) a weld constraint between TCP and part is switched on at the
  pose the part has in the hand when the pick skill's check has passed (and the part's weight
  compensated, as the scenes' known load), and off when the part is released. ``grasp=
  "friction"`` keeps only the fingers' friction (the parts may slip: beyond the learned skills'
  scenes). The wrist sensor is zeroed (:meth:`World.tare_ft`) at the start of every skill.
* **Transfers.** Moving a part from the loading area to the casing is not a learned skill in
  the paper (nor here): between two skills a *scripted* transfer (:func:`transfer`: release if
  the part was placed, lift to :data:`Z_SAFE`, move, descend; minimum-jerk, impedance-
  controlled) brings the robot to the next skill's nominal start pose (the start of its
  per-skill scene without the start jitter), computed from the *current* poses: the measured
  part in the hand, the registered (true) fixture and shaft poses.
* **The chain goes on after a failure**: the next skill starts from whatever state the previous
  one left (e.g. no part in the hand), and its check says what happened.

The randomisation of a chain is drawn from its ``seed``: the scene and start draws from
``TrialRandom(seed)`` (recorded in :attr:`AssemblyScene.info`) and each skill's part draws from
``TrialRandom(1000 * seed + k)`` for the k-th skill of :data:`CHAIN` (recorded in each skill's
``info``). Video: :class:`ChainRecorder` (two cameras side by side, a caption and a timeline).

The record (:meth:`AssemblyResult.save_json`) carries the ``provenance`` block of every stored
result (:func:`lfd.provenance.stamp`: commit, results hash, versions, base seed and the date it
was drawn, or ``tuning``).

CLI: ``lfd assembly --seed S --seed-drawn YYYY-MM-DD --out FILE.mp4 [--json FILE] [--stills DIR]``
(``--tuning`` instead of ``--seed-drawn`` on a tuning seed).
"""

from __future__ import annotations

import json
import math
import sys
import time
import warnings
from collections.abc import Callable
from dataclasses import asdict, dataclass, field, fields
from pathlib import Path

import mujoco
import numpy as np

from lfd.eval.methods import learned_skill
from lfd.eval.sweeps import stamp_after
from lfd.execution import ExecutionConfig, SkillExecutor
from lfd.io import json_ready
from lfd.manifolds import (
    min_jerk,
    pose_inv,
    pose_mul,
    quat_conj,
    quat_log,
    quat_mul,
    quat_to_matrix,
    slerp,
)
from lfd.provenance import stamp
from lfd.sim.impedance import stiffness_matrix
from lfd.sim.render import VideoRecorder
from lfd.sim.robot import GRIPPER_MAX_WIDTH, Q_HOME, TCP_BODY, attach_panda
from lfd.sim.tasks import SKILLS, insert_shaft, mount_gear, slide_peg
from lfd.sim.tasks import params as P
from lfd.sim.tasks.common import (
    BRASS,
    CAPSULE,
    DARK,
    GEAR_RGBA,
    RED,
    STEEL,
    Task,
    TaskWorld,
    TrialRandom,
    add_box,
    add_chamfer_ring,
    add_chamfered_rib,
    add_ring,
    add_slider,
    fixture_body,
    gear_looks,
    hand_pose_in_tcp,
    jittered_start,
    perception_errors,
    pose_from,
    slider_excludes,
)
from lfd.sim.tasks.grasp_gear import GraspGear
from lfd.sim.tasks.insert_shaft import InsertShaft
from lfd.sim.tasks.mount_gear import MountGear
from lfd.sim.tasks.pick_peg import PickPeg
from lfd.sim.tasks.pick_shaft import PickShaft
from lfd.sim.tasks.press_pcb import PressPCB
from lfd.sim.tasks.slide_peg import SlidePeg, wrap_quarter
from lfd.sim.world import look_at_quat, workcell_spec

__all__ = [
    "CHAIN",
    "STATIONS",
    "Z_SAFE",
    "AssemblyScene",
    "AssemblyResult",
    "ChainRecorder",
    "SkillOutcome",
    "build_assembly_casing",
    "build_bored_gear",
    "grasp_correction",
    "chain_schedule",
    "run_assembly",
    "transfer",
]

#: The seven skills in assembly order (paper Sec. VI-A, Table I).
CHAIN: tuple[str, ...] = tuple(SKILLS)
#: Nominal station positions (x, y) on the table [m]: parts in the loading area side by side
#: (along x: the hand is 20 cm wide along y), the casing at the assembly spot, the PCB's motor
#: base beside it.
STATIONS: dict[str, tuple[float, float]] = {
    "gear": (0.38, 0.27),
    "shaft": (0.52, 0.27),
    "peg": (0.64, 0.25),
    "casing": tuple(P.ASSEMBLY_XY),
    "pcb": (0.45, -0.27),
}
#: TCP height of the transfers [m]: the shaft (13.8 cm below the TCP) clears the mounted gear,
#: the peg (9 cm) the inserted shaft's top (18 cm).
Z_SAFE = 0.32
#: Part picked by each pick skill, and the skill that places it.
PICKED = {"grasp_gear": "gear", "pick_shaft": "shaft", "pick_peg": "peg"}
PLACED = {"mount_gear": "gear", "insert_shaft": "shaft", "slide_peg": "peg"}
#: Transfer timing [s]: gripper release, lift, move, descend, settle.
T_RELEASE, T_LIFT, T_MOVE, T_DESCEND, T_SETTLE = 0.5, 1.0, 1.8, 1.2, 0.3
#: Transfer stiffness (translation N/m, rotation Nm/rad), critically damped for the arm's
#: inertia: stiffer than the skills' 400 N/m so that carried parts follow the path closely.
K_TRANSFER = (1500.0, 80.0)
#: Weld of a grasped part to the TCP: stiff (like the part contacts), see ``grasp="weld"``.
WELD_SOLREF = (0.004, 1.0)
#: Angle of the shaft's ribs in the shaft frame is ``teeth_angle + 45 deg + k 90 deg`` (as in
#: slide_peg, whose gaps are at ``teeth_angle + k 90 deg``), teeth_angle ~ U(+-PEG_TEETH_ANGLE).
RIB_Z0 = P.PEG_LATCH_TOP + 0.001 + P.HOLE_DEPTH + P.SHAFT_CLICK_TRAVEL  #: shaft frame
RIB_Z1 = P.PEG_RIB_TOP + P.HOLE_DEPTH + P.SHAFT_CLICK_TRAVEL
BORE_CHAMFER = 0.0015  #: chamfer of the movable gear's bore [m]
WASHER_INNER = 0.010  #: washer inner radius in the chain [m] (the shaft, 8 mm, passes)
HOLE_WALL_OUTER = 0.026  #: outer radius of the hole's wall in the combined casing [m]
CASING_COLUMN = 0.024  #: half width of the casing's central column (the hole) [m]


# ------------------------------------------------------------------------------------------
# Geometry of the combined scene
# ------------------------------------------------------------------------------------------
def build_bored_gear(body, mu: float, washer_force: float, mass: float = P.GEAR_MASS) -> str:
    """The movable gear with a real bore (origin on the axis at the disc bottom, z up): disc and
    hub as rings of boxes around ``GEAR_BORE_RADIUS`` (hub outer face at ``GEAR_HUB_RADIUS``,
    grasped like the solid hub), a ``BORE_CHAMFER`` chamfer at the hub top, the key underneath,
    the look of the teeth, and the retaining washer of slide_peg as a slider in the bore
    (breakaway ``washer_force`` [N], travel ``PEG_LATCH_TRAVEL``, top ``PEG_LATCH_TOP -
    0.001`` above the disc bottom, i.e. at slide_peg's ``WASHER_TOP`` once the gear is seated
    ``0.001`` above the casing). Returns the washer's joint name."""
    dh, H = P.GEAR_DISC_HEIGHT, P.GEAR_HEIGHT
    rb, rh = P.GEAR_BORE_RADIUS, P.GEAR_HUB_RADIUS
    n_disc, n_hub = 16, 12
    add_ring(body, "gear_disc", rb, P.GEAR_RADIUS - 0.004, 0.0, dh, n_disc, rgba=GEAR_RGBA,
             friction=mu, mass=0.75 * mass / n_disc)
    add_ring(body, "gear_hub", rb, rh, dh, H - BORE_CHAMFER, n_hub, rgba=GEAR_RGBA,
             friction=mu, mass=0.13 * mass / n_hub)
    add_ring(body, "gear_collar", rb + BORE_CHAMFER, rh, H - BORE_CHAMFER, H, n_hub,
             rgba=GEAR_RGBA, friction=mu, mass=0.02 * mass / n_hub)
    add_chamfer_ring(body, "gear_chamfer", rb, BORE_CHAMFER, H, n_hub, thickness=0.002,
                     rgba=GEAR_RGBA, friction=mu, mass=1e-4)
    kx, ky, kz = P.GEAR_KEY_SIZE
    add_box(body, "gear_key", (0.5 * kx, 0.5 * ky, 0.5 * kz), (P.GEAR_KEY_X, 0, -0.5 * kz),
            rgba=STEEL, friction=mu, mass=0.1 * mass)
    gear_looks(body, 0.0, bore=False)
    wb, _ = add_slider(body, "washer", (0.0, 0.0, P.PEG_LATCH_TOP - 0.002),
                       travel=P.PEG_LATCH_TRAVEL, frictionloss=washer_force,
                       mass=P.PEG_LATCH_MASS)
    add_ring(wb, "washer_geom", WASHER_INNER, 0.0124, -0.001, 0.001, 8, rgba=BRASS, friction=mu)
    return "washer_slide"


def build_shaft_with_ribs(body, mu: float, teeth_angle: float) -> None:
    """The drive shaft (origin at its bottom tip, z along it) with slide_peg's four ribs, which
    in the chain belong to the shaft: radii 6-9.5 mm, from ``RIB_Z0`` to ``RIB_Z1`` (shaft
    frame: slide_peg's washer top + 1 mm to its rib top once the shaft is clicked in)."""
    r = P.SHAFT_RADIUS
    add_box(body, "shaft_geom", (r, 0.5 * P.SHAFT_LENGTH - r), (0, 0, 0.5 * P.SHAFT_LENGTH),
            geomtype=CAPSULE, rgba=STEEL, friction=mu, mass=P.SHAFT_MASS)
    for k in range(P.PEG_N_KEYS):
        a = teeth_angle + math.pi / 4 + k * math.pi / 2
        add_chamfered_rib(body, f"shaft_rib{k}", a, RIB_Z0, RIB_Z1, mu, mass=1e-3)


def build_assembly_casing(fx, mu: float, click_force: float, latch_force: float) -> None:
    """The motor casing of the chain (fixture frame): mount_gear's tunnel along y at
    ``x = GEAR_KEY_X`` with its seat latch (joint ``seat_latch_slide``, breakaway
    ``latch_force``) and insert_shaft's 1 mm-clearance hole on the axis with its chamfer and
    click plunger (joint ``plunger_slide``, breakaway ``click_force``), the same dimensions as
    in the two skills' scenes except the hole's wall (outer radius ``HOLE_WALL_OUTER``)."""
    hx, hy = 0.5 * P.MOTOR_BASE_SIZE[0], 0.5 * P.MOTOR_BASE_SIZE[1]
    zc, c = P.CASING_TOP, CASING_COLUMN
    x0, x1 = P.GEAR_KEY_X - 0.5 * P.TUNNEL_WIDTH, P.GEAR_KEY_X + 0.5 * P.TUNNEL_WIDTH
    y0, y1 = P.TUNNEL_ENTRY_Y - 0.002, 0.5 * P.GEAR_KEY_SIZE[1] + 0.0005
    floor = zc - P.TUNNEL_DEPTH
    low = zc - 0.020
    seat_y0 = -0.5 * P.GEAR_KEY_SIZE[1] - 0.0005
    bottom = zc - P.HOLE_DEPTH
    plunger_h = 0.006
    col_floor = bottom - plunger_h - P.SHAFT_CLICK_TRAVEL - 0.001

    def box(name, xa, xb, ya, yb, za, zb, rgba=DARK):
        add_box(fx, name, (0.5 * (xb - xa), 0.5 * (yb - ya), 0.5 * (zb - za)),
                (0.5 * (xa + xb), 0.5 * (ya + yb), 0.5 * (za + zb)), rgba=rgba, friction=mu)

    # around the central column
    box("casing_nx", -hx, -c, -hy, hy, 0.0, zc)
    box("casing_py", -c, c, c, hy, 0.0, zc)
    box("casing_ny", -c, c, -hy, -c, 0.0, zc)
    box("casing_column", -c, c, -c, c, 0.0, col_floor)
    # the tunnel side (x > c), as in mount_gear
    box("casing_base", c, hx, -hy, hy, 0.0, low)
    for layer, za, zb in (("top", floor, zc), ("mid", low, floor)):
        box(f"casing_{layer}_left", c, x0, -hy, hy, za, zb)
        box(f"casing_{layer}_right", x1, hx, -hy, hy, za, zb)
        box(f"casing_{layer}_back", x0, x1, y1, hy, za, zb)
    box("casing_top_front", x0, x1, -hy, y0, floor, zc)
    box("casing_mid_front", x0, x1, -hy, seat_y0, low, floor, rgba=(0.4, 0.4, 0.42, 1))
    lb, _ = add_slider(fx, "seat_latch", (P.GEAR_KEY_X, 0.5 * (seat_y0 + y1), floor - 0.003),
                       travel=P.MOUNT_LATCH_TRAVEL, frictionloss=latch_force,
                       mass=P.MOUNT_LATCH_MASS)
    add_box(lb, "seat_latch_geom", (0.5 * P.TUNNEL_WIDTH - 0.0005,
                                    0.5 * (y1 - seat_y0) - 0.0003, 0.003), (0, 0, 0),
            rgba=RED, friction=mu)
    # the hole (as lfd.sim.tasks.common.build_hole)
    add_ring(fx, "hole_wall", P.HOLE_RADIUS, HOLE_WALL_OUTER, col_floor, zc - P.HOLE_CHAMFER,
             P.HOLE_SIDES, rgba=STEEL, friction=mu)
    add_chamfer_ring(fx, "hole_chamfer", P.HOLE_RADIUS, P.HOLE_CHAMFER, zc, P.HOLE_SIDES,
                     rgba=STEEL, friction=mu)
    add_ring(fx, "hole_collar", P.HOLE_RADIUS + P.HOLE_CHAMFER, HOLE_WALL_OUTER,
             zc - P.HOLE_CHAMFER, zc, P.HOLE_SIDES, rgba=STEEL, friction=mu)
    b, _ = add_slider(fx, "plunger", (0, 0, bottom - 0.5 * plunger_h),
                      travel=P.SHAFT_CLICK_TRAVEL, frictionloss=click_force, mass=P.PLUNGER_MASS)
    add_box(b, "plunger_geom", (0.006, 0.006, 0.5 * plunger_h), (0, 0, 0), rgba=RED, friction=mu)


# ------------------------------------------------------------------------------------------
# The skills' task classes as views on the combined scene
# ------------------------------------------------------------------------------------------
class _ChainGraspGear(GraspGear):
    def build_part(self, body) -> None:
        build_bored_gear(body, self.mu, self.washer_force)


class _ChainPickShaft(PickShaft):
    def build_part(self, body) -> None:
        build_shaft_with_ribs(body, self.mu, self.teeth_angle)


class _ChainSlidePeg(SlidePeg):
    """slide_peg on the chain's shaft: the object frame (the shaft's top, with the casing's
    orientation) is the shaft's registered pose at the skill's start, not the scene's constant."""

    registered_top: np.ndarray | None = None

    def shaft_top_pose(self) -> np.ndarray:
        if self.registered_top is None:
            return super().shaft_top_pose()
        return self.registered_top.copy()

    def start_pose(self) -> np.ndarray:
        top = self.shaft_top_pose()
        peg = pose_from(top[:3] + [0, 0, 0.02], quat=self.fixture_pose[3:])
        return self.tcp_for_peg(peg)


_VIEW_CLASSES: dict[str, type[Task]] = {
    "grasp_gear": _ChainGraspGear, "mount_gear": MountGear, "pick_shaft": _ChainPickShaft,
    "insert_shaft": InsertShaft, "pick_peg": PickPeg, "slide_peg": _ChainSlidePeg,
    "press_pcb": PressPCB,
}


def _view(skill: str, seed: int) -> Task:
    """An instance of the skill's task class that is not built as its own scene: it holds the
    skill's randomisation (``TrialRandom(seed)``, friction drawn first as in ``Task``) and,
    once the combined scene is compiled, points at its model and data, so that the class's own
    ``frames``, ``start_pose``, monitors and ``check`` run on the chain."""
    cls = _VIEW_CLASSES[skill]
    v = cls.__new__(cls)
    v.seed = int(seed)
    v.rand = TrialRandom(v.seed)
    v.info = v.rand.info
    v.T = float(P.DURATION[skill])
    v.settle = float(P.SETTLE)
    v.mu = v.rand.uniform("friction", *P.FRICTION_RANGE)
    v.part_offset = None
    v.monitor_state = {}
    # what the chain's methods are told: the skill's frames at the default perception level,
    # with the registration error of the view's seed (as Task.__init__ draws it)
    v.perception = P.perception_level(P.DEFAULT_PERCEPTION)
    v.perception_error = perception_errors(v.seed, v.perception)
    v.info["perception"] = v.perception.name
    v.info["perception_error"] = {f: [float(x) for x in e] for f, e in v.perception_error.items()}
    # the chain runs on the ideal plant (the robot is its controller's model): its scene holds
    # every part at once and carries them by welds, which the plant levels' payload model of a
    # single held part (Task._add_payload_model) does not cover yet
    v.plant = P.PLANT["ideal"]
    v.plant_draws = {}
    v.held_part = None
    v.info["plant"] = v.plant.name
    return v


def _shift_body(spec: mujoco.MjSpec, name: str, dxy: np.ndarray) -> None:
    b = spec.body(name)
    b.pos = [b.pos[0] + dxy[0], b.pos[1] + dxy[1], b.pos[2]]


def _shift_pose(pose: np.ndarray, dxy: np.ndarray) -> np.ndarray:
    out = np.array(pose, dtype=float)
    out[:2] += dxy
    return out


class AssemblyScene:
    """One scene with every fixture and part of the seven skills (see the module docstring).

    Attributes: ``world`` (:class:`TaskWorld`), ``views`` (skill -> its task-class view on this
    scene), ``info`` (the chain's own draws), ``casing_pose``, ``grasp`` mode, ``build_time``.
    """

    def __init__(self, seed: int = 0, *, grasp: str = "weld", ft_noise: bool = True):
        if grasp not in ("weld", "friction"):
            raise ValueError(f"grasp must be 'weld' or 'friction', got {grasp!r}")
        t0 = time.perf_counter()
        self.seed = int(seed)
        self.grasp = grasp
        self.rand = TrialRandom(self.seed)
        self.info = self.rand.info
        self.views = {s: _view(s, 1000 * self.seed + k) for k, s in enumerate(CHAIN)}
        spec = workcell_spec(robot=False)
        spec.compiler.fusestatic = False
        spec.option.noslip_iterations = P.NOSLIP_ITERATIONS
        spec.option.iterations = P.SOLVER_ITERATIONS
        with warnings.catch_warnings():
            warnings.filterwarnings("ignore", message="Attaching a spec with an empty prefix")
            attach_panda(spec)
        with slider_excludes(spec):
            self._build(spec)
        self._add_welds(spec)
        self._add_cameras(spec)
        fstd = self.rand.uniform("ft_noise_force", *P.FT_NOISE_FORCE) if ft_noise else 0.0
        tstd = self.rand.uniform("ft_noise_torque", *P.FT_NOISE_TORQUE) if ft_noise else 0.0
        self.spec = spec
        self.world = TaskWorld.from_spec(spec, ft_noise=(fstd, tstd), seed=self.rand.rng)
        self.model, self.data = self.world.model, self.world.data
        for v in self.views.values():
            v.world, v.model, v.data = self.world, self.model, self.data
            v._resolve()
        self.world.post_hooks.append(self._guard)
        # the start: grasp_gear's start pose with the start jitter of a Task
        first = self.views[CHAIN[0]]
        start, posture = jittered_start(self.rand, first.start_pose())
        q0 = Task._ik(first, start, posture)
        self.world.set_nullspace(q_null=q0)
        self.world.reset(q0=q0, gripper_width=first.start_width)
        self.held: str | None = None
        self.build_time = time.perf_counter() - t0

    # -- construction ---------------------------------------------------------------------
    def _build(self, spec: mujoco.MjSpec) -> None:
        v = self.views
        r = self.rand
        # parts in the loading area, built by the pick skills' own build (moved to stations)
        v["grasp_gear"].washer_force = v["slide_peg"].rand.breakaway("latch_force_scale",
                                                                     P.PEG_LATCH_FORCE)
        self.teeth_angle = v["pick_shaft"].teeth_angle = v["slide_peg"].rand.sym(
            "teeth_angle", P.PEG_TEETH_ANGLE_RANGE)
        for skill, station, holder in (("grasp_gear", "gear", "pedestal"),
                                       ("pick_shaft", "shaft", "rack"),
                                       ("pick_peg", "peg", "peg_holder")):
            pv = v[skill]
            pv.build(spec)
            d = np.subtract(STATIONS[station], P.LOADING_XY)
            _shift_body(spec, holder, d)
            _shift_body(spec, pv.part, d)
            pv.holder_pose = _shift_pose(pv.holder_pose, d)
            pv.fixture_pose = pv.holder_pose
            pv.part_rest = _shift_pose(pv.part_rest, d)
        # the casing (one jitter draw), shared by mount_gear, insert_shaft and slide_peg
        self.casing_pose = r.fixture_pose("casing", STATIONS["casing"])
        mv, iv, sv = v["mount_gear"], v["insert_shaft"], v["slide_peg"]
        mv.latch_force = mv.rand.breakaway("latch_force_scale", P.MOUNT_LATCH_FORCE)
        iv.click_force = iv.rand.breakaway("click_force_scale", P.SHAFT_CLICK_FORCE)
        sv.latch_force = v["grasp_gear"].washer_force
        sv.teeth_angle = self.teeth_angle
        for fv in (mv, iv, sv):
            fv.fixture_pose = self.casing_pose.copy()
        fx = fixture_body(spec, "motor_casing", self.casing_pose)
        build_assembly_casing(fx, mv.mu, iv.click_force, mv.latch_force)
        # the PCB station: press_pcb's own build, moved beside the casing
        pv = v["press_pcb"]
        pv.build(spec)
        d = np.subtract(STATIONS["pcb"], P.ASSEMBLY_XY)
        _shift_body(spec, "motor_base", d)
        pv.fixture_pose = _shift_pose(pv.fixture_pose, d)

    def _add_welds(self, spec: mujoco.MjSpec) -> None:
        for part in PICKED.values():
            eq = spec.add_equality()
            eq.name = f"hold_{part}"
            eq.type = mujoco.mjtEq.mjEQ_WELD
            eq.objtype = mujoco.mjtObj.mjOBJ_BODY
            eq.name1 = TCP_BODY
            eq.name2 = part
            eq.active = False
            eq.solref = list(WELD_SOLREF)
            eq.solimp = list(P.PART_SOLIMP)

    def _add_cameras(self, spec: mujoco.MjSpec) -> None:
        def cam(name, eye, target, fovy):
            c = spec.worldbody.add_camera()
            c.name = name
            c.pos = list(eye)
            c.quat = look_at_quat(np.asarray(eye, float), np.asarray(target, float))
            c.fovy = fovy

        cam("assembly", (1.45, -0.55, 0.85), (0.5, 0.0, 0.12), 42.0)
        ld = np.mean([STATIONS[k] for k in ("gear", "shaft", "peg")], axis=0)
        t = np.array([ld[0], ld[1], 0.08])
        cam("cam_loading", t + [0.34, -0.36, 0.22], t, 40.0)
        t = np.array([*self.casing_pose[:2], P.CASING_TOP + 0.05])
        cam("cam_casing", t + [0.30, -0.26, 0.18], t, 40.0)
        t = np.array([*STATIONS["pcb"], P.PCB_BASE_TOP])
        cam("cam_pcb", t + [0.30, -0.25, 0.20], t, 40.0)

    def _guard(self, world) -> None:
        d = world.data
        if not (np.isfinite(d.qpos).all() and np.isfinite(d.qvel).all()):
            raise RuntimeError(f"assembly: simulation state is not finite at t={d.time:.4f}")

    # -- state --------------------------------------------------------------------------
    def body_pose(self, name: str) -> np.ndarray:
        bid = self.model.body(name).id
        return np.concatenate([self.data.xpos[bid], self.data.xquat[bid]])

    def part_in_tcp(self, part: str) -> np.ndarray:
        """The pose of ``part`` in the TCP frame now (MuJoCo's true poses)."""
        return pose_mul(pose_inv(self.body_pose(TCP_BODY)), self.body_pose(part))

    def hold(self, part: str) -> None:
        """The grasped ``part`` becomes the robot's known load; with ``grasp="weld"`` it is
        welded to the TCP at its current pose in the hand (see the module docstring)."""
        m, d = self.model, self.data
        mujoco.mj_forward(m, d)
        bid = m.body(part).id
        m.body_gravcomp[bid] = 1.0
        if self.grasp == "weld":
            eid = m.equality(f"hold_{part}").id
            rel = self.part_in_tcp(part)
            # weld data: anchor (3, in body2), relpose of body2 in body1 (pos 3, quat 4), scale
            m.eq_data[eid, 0:3] = 0.0
            m.eq_data[eid, 3:6] = rel[:3]
            m.eq_data[eid, 6:10] = rel[3:]
            m.eq_data[eid, 10] = 1.0
            d.eq_active[eid] = 1
        self.held = part

    def release(self) -> None:
        """Let go of the held part: weld off, weight no longer compensated (the caller opens
        the fingers)."""
        if self.held is None:
            return
        m = self.model
        m.body_gravcomp[m.body(self.held).id] = 0.0
        if self.grasp == "weld":
            self.data.eq_active[m.equality(f"hold_{self.held}").id] = 0
        self.held = None


# ------------------------------------------------------------------------------------------
# Scripted transfers between skills (not learned)
# ------------------------------------------------------------------------------------------
def _segment(world, a: np.ndarray, b: np.ndarray, duration: float, K) -> None:
    """Impedance-controlled minimum-jerk motion from pose ``a`` to ``b`` (geodesic rotation)."""
    n = max(1, int(round(duration / world.dt)))
    w = quat_log(quat_mul(b[3:], quat_conj(a[3:])))  # world-frame rotation vector a -> b
    dp = b[:3] - a[:3]
    for i in range(1, n + 1):
        s, ds = min_jerk(i / n, 1)
        pose = np.concatenate([a[:3] + s * dp, slerp(a[3:], b[3:], s)])
        twist = np.concatenate([dp, w]) * ds / duration
        world.command(pose, twist, None, K)
        world.step(1)


def transfer(world, target: np.ndarray, *, z_safe: float = Z_SAFE, gripper: float | None = None,
             release: bool = False, ik: Callable | None = None) -> float:
    """Scripted transfer to ``target`` (7-pose): open the fingers first if ``release``, lift to
    ``z_safe``, move above the target (rotating on the way), descend, settle; the fingers go to
    ``gripper`` [m] during the lift (None: unchanged). Stiffness :data:`K_TRANSFER` with the
    controller's damping rule (critical for the arm's task-space inertia, as every method).
    ``ik(pose, q_init)`` gives the null-space posture at the target (started from ``Q_HOME``, as the
    per-skill scenes' start). Returns
    the duration [s]."""
    t0 = world.time
    K = stiffness_matrix(*K_TRANSFER)
    cur = world.observe().tcp_pose
    world.command(cur, None, None, K)
    if release:
        world.set_gripper(GRIPPER_MAX_WIDTH)
        world.step(int(round(T_RELEASE / world.dt)))
    if ik is not None:
        world.set_nullspace(q_null=ik(target, Q_HOME))
    up = np.concatenate([cur[:3], cur[3:]])
    up[2] = max(z_safe, cur[2])
    _segment(world, cur, up, T_LIFT, K)
    if gripper is not None:
        world.set_gripper(float(gripper))
    above = np.concatenate([target[:3], target[3:]])
    above[2] = max(z_safe, target[2])
    _segment(world, up, above, T_MOVE, K)
    _segment(world, above, np.asarray(target, dtype=float), T_DESCEND, K)
    world.command(target, None, None, K)
    world.step(int(round(T_SETTLE / world.dt)))
    return world.time - t0


def chain_schedule() -> list[tuple[str, str, float]]:
    """The planned stages ``(kind, name, duration [s])`` of a chain: each skill's ``T`` plus
    the settle before its check, and a transfer before every skill but the first (with a
    release before the skills that follow a placing skill)."""
    out = []
    for k, s in enumerate(CHAIN):
        if k > 0:
            rel = CHAIN[k - 1] in PLACED
            dur = (T_RELEASE if rel else 0.0) + T_LIFT + T_MOVE + T_DESCEND + T_SETTLE
            out.append(("transfer", f"to {s}", dur))
        out.append(("skill", s, P.DURATION[s] + P.SETTLE))
    return out


# ------------------------------------------------------------------------------------------
# Video
# ------------------------------------------------------------------------------------------
_STATION_CAMERA = {"grasp_gear": "cam_loading", "pick_shaft": "cam_loading",
                   "pick_peg": "cam_loading", "mount_gear": "cam_casing",
                   "insert_shaft": "cam_casing", "slide_peg": "cam_casing",
                   "press_pcb": "cam_pcb"}


class ChainRecorder:
    """The chain's video: the ``assembly`` camera and the station's close-up side by side,
    under them a caption (stage, time, the last checks) and a timeline of
    :func:`chain_schedule` with the current time. A post-step hook; the frames are composed
    here and recorded by a :class:`lfd.sim.render.VideoRecorder` that encodes them to MP4 as
    they come (nothing is kept in memory but the last frame)."""

    BAR = 56

    def __init__(self, world, path: str | Path, *, fps: float = 15.0, width: int = 400,
                 height: int = 300):
        if fps <= 0 or width < 64 or height < 48:
            raise ValueError(f"bad video settings fps={fps}, size={width}x{height}")
        self.path = str(path)
        self.fps = float(fps)
        self.w, self.h = int(width) // 8 * 8, int(height) // 8 * 8
        self.video = VideoRecorder(world, "assembly", self.fps, self.w, self.h, path=self.path,
                                   compose=self._compose, quality=6)
        self.schedule = chain_schedule()
        self.total = sum(d for _, _, d in self.schedule)
        self.stage = ("", "")
        self.camera = "cam_loading"
        self.results: list[tuple[str, bool, str]] = []
        self._font = None

    @property
    def frames(self) -> int:
        """Frames written so far."""
        return self.video.n_frames

    @property
    def last(self) -> np.ndarray | None:
        """The last frame written."""
        return self.video.last

    def set_stage(self, kind: str, name: str, camera: str) -> None:
        self.stage = (kind, name)
        self.camera = camera

    def __call__(self, world) -> None:
        self.video(world)

    def write_frame(self, world, card: list[str] | None = None) -> None:
        """Render and append one frame (``card``: text lines shown instead of the caption)."""
        self.video.add(self._compose(world, card))

    def _compose(self, world, card: list[str] | None = None) -> np.ndarray:
        from PIL import Image, ImageDraw, ImageFont  # deferred: captions of a video only

        top = np.concatenate([self.video.view(world), self.video.view(world, self.camera)],
                             axis=1)
        img = Image.new("RGB", (2 * self.w, self.h + self.BAR), (250, 250, 250))
        img.paste(Image.fromarray(top), (0, 0))
        if self._font is None:
            self._font = ImageFont.load_default(size=14)
        dr = ImageDraw.Draw(img)
        y0 = self.h
        kind, name = self.stage
        t = world.time
        if card is None:
            what = (f"skill {CHAIN.index(name) + 1}/7: {name}  (learned, method 'ours')"
                    if kind == "skill" else f"transfer {name}  (scripted, not learned)")
            dr.text((8, y0 + 4), f"t = {t:5.1f} s   {what}", fill=(0, 0, 0), font=self._font)
            res = "   ".join(f"{s}: {'ok' if ok else r}" for s, ok, r in self.results[-3:])
            dr.text((8, y0 + 21), res, fill=(20, 90, 20), font=self._font)
        # timeline
        x0, x1, yb = 8, 2 * self.w - 8, y0 + self.BAR - 12
        acc = 0.0
        for kind_s, name_s, dur in self.schedule:
            a = x0 + (x1 - x0) * acc / self.total
            b = x0 + (x1 - x0) * (acc + dur) / self.total
            col = (70, 130, 200) if kind_s == "skill" else (190, 190, 190)
            for s, ok, _ in self.results:
                if kind_s == "skill" and s == name_s:
                    col = (60, 160, 80) if ok else (200, 60, 50)
            dr.rectangle([a, yb, b - 1, yb + 8], fill=col)
            acc += dur
        xc = x0 + (x1 - x0) * min(t / self.total, 1.0)
        dr.rectangle([xc - 1, yb - 3, xc + 1, yb + 11], fill=(0, 0, 0))
        if card is not None:
            for i, line in enumerate(card):
                dr.text((8, y0 + 4 + 17 * i), line, fill=(0, 0, 0), font=self._font)
        return np.asarray(img)

    def close(self) -> None:
        self.video.close()


# ------------------------------------------------------------------------------------------
# The chain
# ------------------------------------------------------------------------------------------
@dataclass
class SkillOutcome:
    """One skill of a chain: its check (``success``, ``reason``, ``metrics``), when it ran
    (sim time [s]), the transfer before it [s], and the execution's statistics."""

    skill: str
    success: bool
    reason: str
    metrics: dict
    t_start: float
    t_end: float
    duration: float
    transfer_before: float
    wall_s: float
    replans: int | None = None
    replan_median_ms: float | None = None
    transitions: int = 0
    held_before: str | None = None
    info: dict = field(default_factory=dict)


@dataclass
class AssemblyResult:
    """The outcome of :func:`run_assembly`: per-skill outcomes in chain order, the chain's
    draws, timings, the video path and the stills (skill -> RGB array of its close-up at its
    check), the execution traces (skill -> :class:`~lfd.execution.ExecutionTrace`) and the scene
    in its final state (neither saved)."""

    seed: int
    grasp: str
    method: str
    outcomes: list[SkillOutcome]
    info: dict
    sim_time: float
    wall_s: float
    learn_s: float
    build_s: float
    video: str | None = None
    video_frames: int = 0
    stills: dict = field(default_factory=dict)
    traces: dict = field(default_factory=dict)
    scene: AssemblyScene | None = None
    provenance: dict = field(default_factory=dict)
    command: str = ""

    @property
    def n_success(self) -> int:
        return sum(o.success for o in self.outcomes)

    def rows(self) -> list[dict]:
        """Per-skill outcomes, one dict per skill (as a DataFrame in the book:
        ``lfd.paper.tables.assembly.table(result)``)."""
        return [{"skill": o.skill, "success": o.success, "reason": o.reason,
                 "start [s]": round(o.t_start, 2), "duration [s]": round(o.duration, 2),
                 "transfer before [s]": round(o.transfer_before, 2),
                 "wall [s]": round(o.wall_s, 2), "re-plans": o.replans,
                 "re-plan median [ms]": (None if o.replan_median_ms is None
                                         else round(o.replan_median_ms, 3))}
                for o in self.outcomes]

    def to_dict(self) -> dict:
        skip = ("stills", "traces", "scene")
        d = {f.name: getattr(self, f.name) for f in fields(self) if f.name not in skip}
        d["outcomes"] = [asdict(o) for o in self.outcomes]
        d["n_success"] = self.n_success
        return json_ready(d)

    def save_json(self, path: str | Path) -> str:
        Path(path).parent.mkdir(parents=True, exist_ok=True)
        Path(path).write_text(json.dumps(self.to_dict(), indent=1))
        return str(path)

    @classmethod
    def load_json(cls, path: str | Path) -> AssemblyResult:
        """A record saved by :meth:`save_json`; one written before records carried the
        ``provenance`` block has its old ``versions`` (with the short commit ``git``) there,
        without a results hash (so a page calls it stale)."""
        d = json.loads(Path(path).read_text())
        d.pop("n_success", None)
        if "versions" in d:
            old = dict(d.pop("versions"))
            d.setdefault("provenance", {"commit": old.pop("git", ""), "versions": old})
        d["outcomes"] = [SkillOutcome(**o) for o in d["outcomes"]]
        return cls(**d)


def _start_target(scene: AssemblyScene, skill: str) -> np.ndarray:
    """The next skill's nominal start pose from the current state of the scene."""
    v = scene.views[skill]
    if skill == "mount_gear":
        v.gear_in_tcp = scene.part_in_tcp("gear")
    elif skill == "insert_shaft":
        v.shaft_in_tcp = scene.part_in_tcp("shaft")
    elif skill == "slide_peg":
        v.peg_in_tcp = scene.part_in_tcp("peg")
        _register_shaft(scene)
    return v.start_pose()


def _nominal_in_tcp(skill: str) -> np.ndarray:
    """The part's pose in the hand in the skill's own scene (without the grasp jitter): what
    the skill was demonstrated and learned with."""
    depth = {"mount_gear": mount_gear.GRASP_HEIGHT,
             "insert_shaft": P.SHAFT_LENGTH - insert_shaft.GRASP_FROM_TOP,
             "slide_peg": P.PEG_LENGTH - slide_peg.GRASP_FROM_TOP}[skill]
    return hand_pose_in_tcp(depth)


def grasp_correction(scene: AssemblyScene, skill: str) -> np.ndarray:
    """World transform ``C`` (7-pose) that moves the placing ``skill``'s task frames so that the
    part, not the TCP, follows the learned plan: ``C = S_meas S_nom^-1`` with ``S`` the skill's
    start pose for the part's measured pose in the hand and for the nominal one
    (:func:`_nominal_in_tcp`). Exact for the start orientation; the skills keep the hand's
    orientation but for slide_peg's twist (error ~ offset x sin(twist))."""
    v = scene.views[skill]
    attr = {"mount_gear": "gear_in_tcp", "insert_shaft": "shaft_in_tcp",
            "slide_peg": "peg_in_tcp"}[skill]
    meas = getattr(v, attr)
    S_meas = v.start_pose()
    setattr(v, attr, _nominal_in_tcp(skill))
    try:
        S_nom = v.start_pose()
    finally:
        setattr(v, attr, meas)
    return pose_mul(S_meas, pose_inv(S_nom))


def _register_shaft(scene: AssemblyScene) -> None:
    """slide_peg's object frame from the shaft's true pose (a camera's registration of a round
    shaft): its top on its axis, with the casing's orientation (the teeth angle is not seen);
    the teeth angle of its check (the scene's truth) follows the shaft's turn in its hole."""
    v = scene.views["slide_peg"]
    sh = scene.body_pose("shaft")
    top = pose_mul(sh, pose_from([0, 0, P.SHAFT_LENGTH]))[:3]
    local = pose_mul(pose_inv(scene.casing_pose), sh)
    R = quat_to_matrix(local[3:])
    yaw = math.atan2(R[1, 0], R[0, 0])
    v.teeth_angle = wrap_quarter(yaw + scene.teeth_angle)
    v.registered_top = pose_from(top, quat=scene.casing_pose[3:])  # a round shaft: no teeth
    v.info["teeth_angle_registered"] = float(v.teeth_angle)


def run_assembly(seed: int = 0, *, video: str | Path | None = None, fps: float = 15.0,
                 width: int = 400, height: int = 300, grasp: str = "weld",
                 method: str = "ours", config: ExecutionConfig | None = None,
                 stills: bool = True, still_size: tuple[int, int] = (480, 360),
                 compensate_grasp: bool = True, n_skills: int = len(CHAIN),
                 progress: bool = False, seed_drawn: str | None = None) -> AssemblyResult:
    """Run the seven skills of :data:`CHAIN` one after another in one :class:`AssemblyScene`.

    Each skill: scripted :func:`transfer` to its nominal start pose (except the first), the
    sensor zeroed, the null-space posture set as in a per-skill scene (IK of the start pose
    from ``Q_HOME``), the learned skill
    (``method``: ``"ours"`` or ``"pose"``, :func:`lfd.eval.methods.learned_skill`) executed by
    :class:`~lfd.execution.SkillExecutor` with the skill's frames for ``T`` seconds, held for
    ``SETTLE``, then the skill's check. A pick that passes its check makes its part the held
    part (:meth:`AssemblyScene.hold`); a placing skill's part is released by the next
    transfer. ``compensate_grasp``: the placing skills' task frames are moved by
    :func:`grasp_correction` (the part's offset in the hand, as a robot that registers the
    grasped part would; the pick skills leave offsets of millimetres that the per-skill scenes,
    with +-0.5 mm, never showed the placing skills). ``video``: MP4 path
    (:class:`ChainRecorder`); ``stills``: a close-up of each skill at its check
    (``still_size`` = width, height); ``n_skills``: run only the first ``n_skills`` skills of
    the chain; ``seed_drawn``: the date the seed was drawn (``None``: a tuning run), recorded in
    the result's ``provenance`` (:func:`lfd.provenance.stamp`, stamped before the run and
    checked after it as a sweep's is, :func:`lfd.eval.sweeps.stamp_after`)."""
    if method not in ("ours", "pose"):
        raise ValueError(f"method must be 'ours' or 'pose', got {method!r}")
    if not 1 <= int(n_skills) <= len(CHAIN):
        raise ValueError(f"n_skills must be in 1..{len(CHAIN)}, got {n_skills!r}")
    chain = CHAIN[:int(n_skills)]
    block = stamp(seed, seed_drawn)
    t_wall = time.perf_counter()
    t0 = time.perf_counter()
    skills = {s: learned_skill(s, method) for s in chain}
    learn_s = time.perf_counter() - t0
    scene = AssemblyScene(seed, grasp=grasp)
    world = scene.world
    rec = None
    if video is not None:
        Path(video).parent.mkdir(parents=True, exist_ok=True)
        rec = ChainRecorder(world, video, fps=fps, width=width, height=height)
        world.post_hooks.append(rec)
    still_r = mujoco.Renderer(scene.model, height=still_size[1], width=still_size[0]) \
        if stills else None
    outcomes: list[SkillOutcome] = []
    images: dict[str, np.ndarray] = {}
    traces: dict = {}
    ik_view = scene.views[CHAIN[0]]

    def ik(pose, q):
        return Task._ik(ik_view, pose, q)

    try:
        for k, skill in enumerate(chain):
            v = scene.views[skill]
            t_tr = 0.0
            if k > 0:
                if rec is not None:
                    rec.set_stage("transfer", f"to {skill}", _STATION_CAMERA[skill])
                release = CHAIN[k - 1] in PLACED
                if release:
                    scene.release()
                target = _start_target(scene, skill)
                t_tr = transfer(world, target, gripper=v.start_width, release=release, ik=ik)
            if rec is not None:
                rec.set_stage("skill", skill, _STATION_CAMERA[skill])
            held_before = scene.held
            # the null-space posture of a per-skill scene: IK of the start pose from Q_HOME
            world.set_nullspace(q_null=ik(world.observe().tcp_pose, Q_HOME))
            world.tare_ft()
            v.start_tcp = world.observe().tcp_pose.copy()
            v.init_monitors()
            world.post_hooks.append(v.monitor)
            ts, tw = world.time, time.perf_counter()
            perceive = v.frames
            if compensate_grasp and skill in PLACED and held_before == PLACED[skill]:
                C = grasp_correction(scene, skill)
                v.info["grasp_correction"] = [float(x) for x in C]

                def perceive(v=v, C=C):
                    return {n: (p if n == "robot" else pose_mul(C, p))
                            for n, p in v.frames().items()}

            ex = SkillExecutor(skills[skill], world, perceive, v.T, config,
                               meta={"method": method, "seed": int(v.seed), "chain": int(seed)})
            trace = ex.run(progress=progress)
            traces[skill] = trace
            world.step(int(round(v.settle / world.dt)))
            ok, reason, metrics = v.check()
            world.post_hooks.remove(v.monitor)
            stats = trace.replan_stats()
            out = SkillOutcome(
                skill=skill, success=bool(ok), reason=reason, metrics=json_ready(metrics),
                t_start=ts, t_end=world.time, duration=world.time - ts, transfer_before=t_tr,
                wall_s=time.perf_counter() - tw, replans=stats.get("n"),
                replan_median_ms=stats.get("median_ms"),
                transitions=int((trace.replans["d_y"] > 0).sum()), held_before=held_before,
                info=json_ready(dict(v.info)))
            outcomes.append(out)
            if rec is not None:
                rec.results.append((skill, out.success, out.reason))
            if still_r is not None:
                mujoco.mj_forward(scene.model, scene.data)
                still_r.update_scene(scene.data, camera=_STATION_CAMERA[skill])
                images[skill] = still_r.render().copy()
            if progress:
                print(f"{skill}: {reason} ({out.wall_s:.1f} s wall)", file=sys.stderr)
            if skill in PICKED and ok:
                scene.hold(PICKED[skill])
        if rec is not None:
            n = sum(o.success for o in outcomes)
            card = [f"chain seed {seed}: {n}/{len(chain)} skills passed their physical checks "
                    f"(sim time {world.time:.1f} s)",
                    "  ".join(f"{o.skill}: {'ok' if o.success else o.reason}"
                              for o in outcomes)]
            for _ in range(int(2.5 * fps)):
                rec.write_frame(world, card=card)
    finally:
        if rec is not None:
            world.post_hooks.remove(rec)
            rec.close()
        if still_r is not None:
            still_r.close()
    return AssemblyResult(
        seed=int(seed), grasp=grasp, method=method, outcomes=outcomes,
        info=json_ready(dict(scene.info)), sim_time=world.time,
        wall_s=time.perf_counter() - t_wall, learn_s=learn_s, build_s=scene.build_time,
        video=None if video is None else str(video),
        video_frames=0 if rec is None else rec.frames, stills=images, traces=traces,
        scene=scene, provenance=stamp_after(block),
        command=f"lfd assembly --seed {int(seed)} --grasp {grasp} --method {method}"
                + (f" --seed-drawn {block['seed_drawn']}" if block["seed_drawn"] else " --tuning")
                + ("" if compensate_grasp else " --no-compensate"))
