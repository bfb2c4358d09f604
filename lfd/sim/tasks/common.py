"""Shared machinery of the task scenes: geometry builders, the per-trial randomisation, the
:class:`Task` base class and :class:`TaskWorld` (a :class:`lfd.sim.world.World` that runs the
task's monitors and disturbance hooks at every physics step).

Conventions: poses are ``[x, y, z, qw, qx, qy, qz]`` (world frame); a *fixture frame* has its
origin on the table top under the motor axis, z up. Parts held in the hand are child bodies of
``panda_hand_tcp`` (downstream of the wrist F/T sensor, so the sensor feels their contacts);
such a body has ``gravcomp = 1``: the robot's load model knows the part's weight, as a Franka
configured with ``setLoad`` (the World's F/T calibration removes the weight of the whole hand
subtree, part included). Parts to be picked are free bodies grasped by friction only.
"""

from __future__ import annotations

import math
import time
import warnings
from abc import ABC, abstractmethod
from collections.abc import Callable, Sequence
from contextlib import contextmanager
from dataclasses import dataclass, field

import mujoco
import numpy as np

from lfd.manifolds import matrix_to_quat, pose_mul, quat_conj, quat_log, quat_mul, quat_to_matrix
from lfd.sim.robot import (
    ARM_JOINTS,
    GRIPPER_MAX_WIDTH,
    Q_HOME,
    TCP_BODY,
    JointFriction,
    attach_panda,
)
from lfd.sim.tasks import params as P
from lfd.sim.world import World, look_at_quat, workcell_spec

__all__ = [
    "BOX",
    "CAPSULE",
    "CYLINDER",
    "TaskWorld",
    "Task",
    "TrialRandom",
    "MOVABLE_FIXTURES",
    "check_part_offset",
    "perceive",
    "perception_errors",
    "plant_draws",
    "apply_plant",
    "plant_world_options",
    "jittered_start",
    "subtree_mask",
    "pose_from",
    "quat_yaw",
    "add_box",
    "add_ring",
    "add_chamfer_ring",
    "add_slider",
    "slider_excludes",
    "gear_looks",
    "R_DOWN",
]

BOX = mujoco.mjtGeom.mjGEOM_BOX
CAPSULE = mujoco.mjtGeom.mjGEOM_CAPSULE
CYLINDER = mujoco.mjtGeom.mjGEOM_CYLINDER
SPHERE = mujoco.mjtGeom.mjGEOM_SPHERE

#: TCP orientation "pointing down" (hand z along world -z, hand x along world x).
R_DOWN = np.diag([1.0, -1.0, -1.0])

# colours
STEEL = (0.62, 0.64, 0.68, 1.0)
ALU = (0.75, 0.76, 0.78, 1.0)
DARK = (0.22, 0.23, 0.25, 1.0)
GEAR_RGBA = (0.85, 0.55, 0.15, 1.0)
PCB_RGBA = (0.05, 0.45, 0.2, 1.0)
BRASS = (0.8, 0.65, 0.25, 1.0)
RED = (0.8, 0.15, 0.1, 1.0)
BLUE = (0.2, 0.35, 0.75, 1.0)


# ------------------------------------------------------------------------------------------
# Pose helpers (w, x, y, z quaternions)
# ------------------------------------------------------------------------------------------
def quat_yaw(yaw: float) -> np.ndarray:
    """Quaternion of a rotation by ``yaw`` about world z."""
    return np.array([math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2)])


def pose_from(pos: Sequence[float], R: np.ndarray | None = None, quat=None) -> np.ndarray:
    """7-pose from a position and a rotation matrix or quaternion (default identity)."""
    if quat is None:
        quat = np.array([1.0, 0, 0, 0]) if R is None else matrix_to_quat(np.asarray(R))
    q = np.asarray(quat, dtype=float)
    return np.concatenate([np.asarray(pos, dtype=float), q / np.linalg.norm(q)])


def tcp_down(pos: Sequence[float], yaw: float = 0.0) -> np.ndarray:
    """TCP pose at ``pos`` pointing down, rotated by ``yaw`` about world z."""
    Rz = quat_to_matrix(quat_yaw(yaw))
    return pose_from(pos, Rz @ R_DOWN)


# ------------------------------------------------------------------------------------------
# Geometry builders (MjSpec)
# ------------------------------------------------------------------------------------------
def add_box(body, name: str, half: Sequence[float], pos: Sequence[float], *, quat=None,
            rgba=ALU, friction: float = P.FRICTION_FIXTURE, geomtype=BOX, mass=None,
            collide: bool = True, condim: int = 3):
    """Add a (stiff-contact) geom to ``body``; ``collide=False`` makes it visual only."""
    g = body.add_geom()
    g.name = name
    g.type = geomtype
    g.size = list(half) + [0.0] * (3 - len(half))
    g.pos = list(pos)
    if quat is not None:
        g.quat = list(quat)
    g.rgba = list(rgba)
    if collide:
        g.friction = [friction, P.TORSIONAL_FRICTION, 1e-4]
        g.solref = list(P.PART_SOLREF)
        g.solimp = list(P.PART_SOLIMP)
        g.solmix = P.PART_SOLMIX
        g.condim = condim
    else:
        g.contype = 0
        g.conaffinity = 0
        g.group = 1
        g.mass = 0.0
        g.density = 0.0
    if mass is not None:
        g.mass = float(mass)
    return g


def add_ring(body, name: str, r_in: float, r_out: float, z0: float, z1: float, n: int, *,
             phase: float = 0.0, skip: Sequence[int] = (), center=(0.0, 0.0), **kw) -> list:
    """An n-gon ring of boxes around the z axis (a round hole of inscribed radius ``r_in``).

    Box ``i`` sits at angle ``phase + 2 pi i / n``, spans radii ``[r_in, r_out]`` and heights
    ``[z0, z1]``; its tangential half width makes neighbouring boxes meet at ``r_out``.
    """
    geoms = []
    half_t = r_out * math.tan(math.pi / n) * 1.02
    for i in range(n):
        if i in skip:
            continue
        a = phase + 2 * math.pi * i / n
        rc = 0.5 * (r_in + r_out)
        pos = (center[0] + rc * math.cos(a), center[1] + rc * math.sin(a), 0.5 * (z0 + z1))
        geoms.append(add_box(body, f"{name}{i}", (0.5 * (r_out - r_in), half_t, 0.5 * (z1 - z0)),
                             pos, quat=quat_yaw(a), **kw))
    return geoms


def add_chamfer_ring(body, name: str, r_in: float, width: float, z_top: float, n: int, *,
                     center=(0.0, 0.0), thickness: float = 0.004, **kw) -> list:
    """45 deg chamfer of a hole: n boxes whose inner faces form a funnel from radius ``r_in`` at
    ``z_top - width`` to ``r_in + width`` at ``z_top``; nothing sticks out above ``z_top``."""
    geoms = []
    L = width * math.sqrt(2.0)
    half_t = (r_in + width + thickness) * math.tan(math.pi / n) * 1.05
    nrm = np.array([1.0, -1.0]) / math.sqrt(2.0)  # (radial, z): into the material
    for i in range(n):
        a = 2 * math.pi * i / n
        mid = np.array([r_in + 0.5 * width, z_top - 0.5 * width])
        c = mid + 0.5 * thickness * nrm
        # box axes: local x along the face normal (tilted 45 deg), y tangential, z along face
        q = quat_mul(quat_yaw(a), np.array([math.cos(-math.pi / 8), 0.0,
                                            math.sin(-math.pi / 8), 0.0]))
        pos = (center[0] + c[0] * math.cos(a), center[1] + c[0] * math.sin(a), c[1])
        geoms.append(add_box(body, f"{name}{i}", (0.5 * thickness, half_t, 0.5 * L), pos,
                             quat=q, **kw))
    return geoms


def add_slider(parent, name: str, pos: Sequence[float], *, travel: float, frictionloss: float,
               mass: float, axis=(0.0, 0.0, -1.0)):
    """A light sliding body (press-fit / click / latch) with a Coulomb breakaway.

    The slide joint along ``axis`` (default down) has range ``[0, travel]``, ``frictionloss``
    [N] (the breakaway force), stiff limits (:data:`params.LIMIT_SOLREF`), armature and damping
    for stability. Returns (body, joint); add geoms to the body. Its contacts with the parent
    (the fixture it slides in) are excluded by :class:`Task` after ``build`` (MuJoCo's parent
    filter does not apply to bodies welded to the world).
    """
    b = parent.add_body()
    b.name = name
    b.pos = list(pos)
    j = b.add_joint()
    j.name = f"{name}_slide"
    j.type = mujoco.mjtJoint.mjJNT_SLIDE
    j.axis = list(axis)
    j.range = [0.0, travel]
    j.limited = mujoco.mjtLimited.mjLIMITED_TRUE
    j.frictionloss = float(frictionloss)
    j.armature = P.LATCH_ARMATURE
    j.damping = [P.LATCH_DAMPING, 0.0, 0.0]
    j.solref_limit = list(P.LIMIT_SOLREF)
    j.solimp_limit = list(P.LIMIT_SOLIMP)
    j.solref_friction = list(P.LIMIT_SOLREF)
    b.mass = float(mass)
    b.explicitinertial = True
    b.inertia = [mass * 1e-4] * 3
    _SLIDERS.append((parent.name, name))
    return b, j


#: (fixture, slider) body names created by :func:`add_slider` during the current ``build``.
_SLIDERS: list[tuple[str, str]] = []


@contextmanager
def slider_excludes(spec: mujoco.MjSpec):
    """Context for building a scene into ``spec``: the sliders that :func:`add_slider` adds
    inside it get a contact exclude with their fixture when it ends (a slider and the body it
    slides in always overlap)."""
    _SLIDERS.clear()
    try:
        yield spec
        for parent, child in _SLIDERS:
            ex = spec.add_exclude()
            ex.bodyname1, ex.bodyname2 = parent, child
    finally:
        _SLIDERS.clear()


# ------------------------------------------------------------------------------------------
# Randomisation
# ------------------------------------------------------------------------------------------
#: The fixture body each skill acts on, moved by ``part_offset`` (see :func:`check_part_offset`):
#: insert_shaft the casing with its hole and the mounted gear, press_pcb the motor base with its
#: pins and the PCB, slide_peg the casing with the gear and the inserted shaft, mount_gear the
#: casing with its tunnel and seat latch. Everything built on the body moves with it.
MOVABLE_FIXTURES: dict[str, str] = {
    "insert_shaft": "motor_casing",
    "press_pcb": "motor_base",
    "slide_peg": "motor_casing",
    "mount_gear": "motor_casing",
}


def subtree_mask(model: mujoco.MjModel, root: int) -> np.ndarray:
    """Mask over ``model``'s bodies: the body ``root`` and all its descendants."""
    mask = np.zeros(model.nbody, dtype=bool)
    for b in range(model.nbody):
        k = b
        while k > 0:
            if k == root:
                mask[b] = True
                break
            k = model.body_parentid[k]
    return mask


def jittered_start(rand: TrialRandom, nominal: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """A trial's start: the TCP pose ``nominal`` moved by the start jitter (x, y, z, yaw) and
    the null-space posture ``Q_HOME`` plus its jitter, drawn from ``rand`` in this order."""
    dx, dy, dyaw = rand.pose_jitter("start", P.JITTER_START_XY, P.JITTER_START_YAW)
    dz = rand.sym("start_dz", P.JITTER_START_XY)
    start = pose_mul(pose_from(nominal[:3] + [dx, dy, dz], quat=quat_yaw(dyaw)),
                     pose_from([0, 0, 0], quat=nominal[3:]))
    posture = Q_HOME + rand.rng.uniform(-P.JITTER_POSTURE, P.JITTER_POSTURE, 7)
    return start, posture


def check_part_offset(part_offset, skill: str) -> tuple[float, float, float] | None:
    """Validate a ``part_offset`` for ``skill``: None, or ``(dx, dy, yaw)`` (m, m, rad) with
    finite values, ``|(dx, dy)| <= 1 m`` and ``|yaw| <= pi``. An all-zero offset is None (the
    scene is then exactly the one without it). Raises ValueError naming the problem."""
    if part_offset is None:
        return None
    try:
        vals = tuple(float(v) for v in part_offset)
    except (TypeError, ValueError):
        raise ValueError(f"part_offset must be (dx, dy, yaw) numbers, not {part_offset!r}") \
            from None
    if len(vals) != 3:
        raise ValueError(f"part_offset must be (dx, dy, yaw) [m, m, rad], got {len(vals)} "
                         f"values: {part_offset!r}")
    if not all(math.isfinite(v) for v in vals):
        raise ValueError(f"part_offset must be finite, got {vals}")
    if math.hypot(vals[0], vals[1]) > 1.0:
        raise ValueError(f"part_offset displacement {math.hypot(vals[0], vals[1]):.3f} m is "
                         f"beyond 1 m (off the table)")
    if abs(vals[2]) > math.pi:
        raise ValueError(f"part_offset yaw {vals[2]:.3f} rad is outside [-pi, pi]")
    if skill not in MOVABLE_FIXTURES:
        raise ValueError(f"part_offset: {skill!r} has no movable fixture; skills with one: "
                         f"{', '.join(MOVABLE_FIXTURES)}")
    if vals == (0.0, 0.0, 0.0):
        return None
    return vals


class TrialRandom:
    """The per-trial random draws (``np.random.default_rng(seed)``), each recorded in ``info``."""

    def __init__(self, seed: int):
        self.seed = int(seed)
        self.rng = np.random.default_rng(self.seed)
        self.info: dict[str, float] = {"seed": self.seed}

    def uniform(self, name: str, lo: float, hi: float) -> float:
        v = float(self.rng.uniform(lo, hi))
        self.info[name] = v
        return v

    def sym(self, name: str, half: float) -> float:
        return self.uniform(name, -half, half)

    def pose_jitter(self, prefix: str, xy: float, yaw: float) -> tuple[float, float, float]:
        return (self.sym(f"{prefix}_dx", xy), self.sym(f"{prefix}_dy", xy),
                self.sym(f"{prefix}_dyaw", yaw))

    def fixture_pose(self, prefix: str, center: Sequence[float]) -> np.ndarray:
        """A fixture's pose on the table: ``center`` (x, y) moved by the fixture jitter (x, y,
        yaw; ``JITTER_FIXTURE_XY``, ``JITTER_FIXTURE_YAW``) drawn as ``prefix``."""
        dx, dy, dyaw = self.pose_jitter(prefix, P.JITTER_FIXTURE_XY, P.JITTER_FIXTURE_YAW)
        return pose_from([center[0] + dx, center[1] + dy, 0.0], quat=quat_yaw(dyaw))

    def breakaway(self, name: str, nominal: float) -> float:
        """A breakaway force of the trial: ``nominal`` times ``U(1 +- BREAKAWAY_SPREAD)`` (the
        part-to-part spread), the factor drawn as ``name``."""
        return nominal * self.uniform(name, 1 - P.BREAKAWAY_SPREAD, 1 + P.BREAKAWAY_SPREAD)


def perception_errors(seed: int, level: P.PerceptionLevel) -> dict[str, np.ndarray]:
    """The registration error ``(dx, dy, dz, dyaw)`` [m, m, m, rad] of each perceived frame
    (:data:`params.PERCEIVED_FRAMES`) of the trial ``seed`` at ``level``: standard normals from
    the trial's perception stream (``default_rng([seed, PERCEPTION_STREAM])``, independent of
    the scene's draws) scaled by the level's standard deviations. Zero at ``exact``."""
    rng = np.random.default_rng([int(seed), P.PERCEPTION_STREAM])
    z = rng.standard_normal((len(P.PERCEIVED_FRAMES), 4))
    return {f: z[i] * level.scaled() for i, f in enumerate(P.PERCEIVED_FRAMES)}


def plant_draws(seed: int, level: P.PlantLevel) -> dict[str, np.ndarray]:
    """The plant's deviations from the controller's model in trial ``seed`` at ``level``
    (:class:`lfd.sim.tasks.params.PlantLevel`): standard normals of the trial's plant stream
    (``default_rng([seed, PLANT_STREAM])``, independent of the scene's and the perception's
    draws, always drawn in this order) scaled by the level. ``mass`` (8: relative, per body of
    :data:`~lfd.sim.tasks.params.PLANT_BODIES`), ``com`` (8, 3: m), ``friction_model`` (7:
    relative error of the controller's friction amplitudes), ``payload_mass`` (1: relative),
    ``payload_com`` (3: m, TCP axes). All zero at ``ideal``."""
    rng = np.random.default_rng([int(seed), P.PLANT_STREAM])
    nb = len(P.PLANT_BODIES)
    z = rng.standard_normal(nb + 3 * nb + 7 + 1 + 3)
    return {"mass": z[:nb] * level.sigma_mass,
            "com": z[nb:4 * nb].reshape(nb, 3) * level.sigma_com,
            "friction_model": z[4 * nb:4 * nb + 7] * level.sigma_friction_model,
            "payload_mass": z[4 * nb + 7:4 * nb + 8] * level.sigma_payload_mass,
            "payload_com": z[4 * nb + 8:] * level.sigma_payload_com}


def apply_plant(spec: mujoco.MjSpec, level: P.PlantLevel, draws: dict[str, np.ndarray]) -> None:
    """Make the robot of ``spec`` (in place, before compiling) the plant of ``level``: the
    inertial parameters of :data:`~lfd.sim.tasks.params.PLANT_BODIES` moved by ``draws``
    (:func:`plant_draws`; inertia tensors scaled with the mass) and the arm joints' stiction
    (``frictionloss``). The sigmoid friction is the world's (``World(plant_friction=...)``).
    Nothing changes at ``ideal``."""
    if level.ideal:
        return
    for i, name in enumerate(P.PLANT_BODIES):
        b = spec.body(name)
        k = 1.0 + float(draws["mass"][i])
        if k <= 0:
            raise ValueError(f"plant level {level.name!r}: mass factor {k} of {name} <= 0")
        b.mass = b.mass * k
        b.fullinertia = np.asarray(b.fullinertia) * k
        b.ipos = np.asarray(b.ipos) + draws["com"][i]
    if level.friction_scale > 0 and level.stiction > 0:
        c = JointFriction(scale=level.friction_scale).coulomb().min(axis=0)
        for i, name in enumerate(ARM_JOINTS):
            spec.joint(name).frictionloss = float(level.stiction * c[i])


def plant_world_options(level: P.PlantLevel, draws: dict[str, np.ndarray]) -> dict:
    """Keywords of :class:`lfd.sim.world.World` for ``level`` and its ``draws``
    (:func:`plant_draws`): the plant's sigmoid friction (``plant_friction``) and the
    controller's friction feed-forward (``friction``, amplitudes off by ``draws``). Empty at
    ``ideal``."""
    opts = {}
    if level.friction_scale > 0:
        opts["plant_friction"] = JointFriction(scale=level.friction_scale)
    if level.compensation > 0:
        k = level.compensation * (1.0 + draws["friction_model"])
        opts["friction"] = JointFriction(scale=np.maximum(k, 0.0))
    return opts


def perceive(pose: np.ndarray, error: np.ndarray) -> np.ndarray:
    """``pose`` as perceived with the registration ``error = (dx, dy, dz, dyaw)``: moved by
    (dx, dy, dz) in the world and turned by dyaw about the world's vertical (left-multiplied
    quaternion). A zero error returns an unchanged copy."""
    pose = np.array(pose, dtype=float)
    if not np.any(error):
        return pose
    pose[:3] += error[:3]
    pose[3:] = quat_mul(quat_yaw(float(error[3])), pose[3:])
    return pose


# ------------------------------------------------------------------------------------------
# World with per-step hooks
# ------------------------------------------------------------------------------------------
class TaskWorld(World):
    """A :class:`World` that calls hooks around every physics step.

    ``pre_hooks``: ``fn(world)`` before each step (e.g. disturbances through
    :meth:`apply_tcp_wrench`); ``post_hooks``: ``fn(world)`` after each step (the task's
    monitors: peak press force, lift height, NaN/instability guard).
    """

    def __init__(self, *args, **kwargs):
        self.pre_hooks: list[Callable[[World], None]] = []
        self.post_hooks: list[Callable[[World], None]] = []
        super().__init__(*args, **kwargs)

    def step(self, n: int = 1) -> None:
        if not self.pre_hooks and not self.post_hooks:
            super().step(n)
            return
        for _ in range(int(n)):
            for h in self.pre_hooks:
                h(self)
            super().step(1)
            for h in self.post_hooks:
                h(self)


# ------------------------------------------------------------------------------------------
# The task base class
# ------------------------------------------------------------------------------------------
@dataclass
class PartState:
    """Bookkeeping of monitored quantities of a trial (updated by the post-step monitors)."""

    values: dict = field(default_factory=dict)


class Task(ABC):
    """A skill's scene, randomised from ``seed``, with its physical success check.

    Subclasses define :attr:`name`, build their fixtures and parts in :meth:`build`, give the
    nominal initial TCP pose (:meth:`start_pose`), the gripper width at the start, the task frames
    and :meth:`check`. Attributes after construction:

    - ``world``: :class:`TaskWorld` (robot at the randomised initial configuration, holding);
    - ``T``: nominal skill duration [s] (paper Table I, :data:`lfd.sim.tasks.params.DURATION`),
      ``settle``: extra time before checking;
    - ``info``: every random draw of the trial (and derived values), for the trial's record;
    - ``build_time``: wall time of scene construction [s].

    ``part_offset=(dx, dy, yaw)`` (the four forceful skills, :data:`MOVABLE_FIXTURES`) moves the
    fixture beyond the randomisation: by (dx, dy) [m] in the world and by ``yaw`` [rad] about
    its own vertical axis, after every draw (the draws, and so the rest of the trial, are those
    of ``seed``); the robot starts where it does without the offset (``start_pose`` of
    ``nominal_fixture_pose``). The offset is recorded in ``info`` (``part_offset_*``). None or
    zero: the scene of ``seed`` exactly. See :mod:`lfd.eval.new_poses`.

    ``perception`` (a level of :data:`lfd.sim.tasks.params.PERCEPTION`, default
    ``calibrated``) is what the methods are told: :meth:`frames` are the true frames
    (:meth:`true_frames`) with the trial's registration error, drawn from a stream of its own,
    so the scene of a seed is the same at every level. Quantities that a camera or a
    calibration would not measure are in no frame.
    """

    name: str = ""
    #: Names of the frames (paper Table I) given by :meth:`frames`.
    frame_names: tuple[str, ...] = ("robot", "object")
    #: Width of the gripper at the start [m].
    start_width: float = GRIPPER_MAX_WIDTH

    def __init__(self, seed: int = 0, *, ft_noise: bool = True, part_offset=None,
                 perception: str = P.DEFAULT_PERCEPTION, plant: str = P.DEFAULT_PLANT):
        t0 = time.perf_counter()
        offset = check_part_offset(part_offset, self.name)
        level = P.perception_level(perception)
        #: the trial's plant level and its deviations from the controller's model
        self.plant = P.plant_level(plant)
        self.plant_draws = plant_draws(int(seed), self.plant)
        #: name of the part held in the hand (set by :meth:`hand_attach`), if any
        self.held_part: str | None = None
        self.seed = int(seed)
        self.rand = TrialRandom(self.seed)
        self.info = self.rand.info
        #: the trial's perception level and registration error per perceived frame
        self.perception = level
        self.perception_error = perception_errors(self.seed, level)
        self.T = float(P.DURATION[self.name])
        self.settle = float(P.SETTLE)
        self.mu = self.rand.uniform("friction", *P.FRICTION_RANGE)
        spec = workcell_spec(robot=False)
        spec.compiler.fusestatic = False
        spec.option.noslip_iterations = P.NOSLIP_ITERATIONS
        spec.option.iterations = P.SOLVER_ITERATIONS
        self.spec = spec
        with warnings.catch_warnings():
            warnings.filterwarnings("ignore", message="Attaching a spec with an empty prefix")
            attach_panda(spec)
        apply_plant(spec, self.plant, self.plant_draws)
        with slider_excludes(spec):
            self.build(spec)
            #: the fixture pose the trial draws (before ``part_offset``): the start follows it
            self.nominal_fixture_pose = getattr(self, "fixture_pose", None)
            self.part_offset = offset
            if offset is not None:
                self._offset_fixture(spec, offset)
        self._add_cameras(spec)
        fstd = self.rand.uniform("ft_noise_force", *P.FT_NOISE_FORCE) if ft_noise else 0.0
        tstd = self.rand.uniform("ft_noise_torque", *P.FT_NOISE_TORQUE) if ft_noise else 0.0
        self.world = TaskWorld.from_spec(spec, ft_noise=(fstd, tstd), seed=self.rand.rng,
                                         **self._plant_options())
        self.model = self.world.model
        self.data = self.world.data
        self._add_payload_model()
        self._resolve()
        # initial configuration: jittered TCP pose and null-space posture
        start, posture = jittered_start(self.rand, self._start_pose_of_trial())
        self.info["posture_jitter"] = [float(v) for v in posture - Q_HOME]
        q0 = self._ik(start, posture)
        self.world.set_nullspace(q_null=q0)
        self.world.reset(q0=q0, gripper_width=self.start_width)
        self.q0 = q0
        self.monitor_state: dict = {}
        self.world.post_hooks.append(self._guard)
        self.init_monitors()
        self.world.post_hooks.append(self.monitor)
        self.start_tcp = self.world.observe().tcp_pose
        self.info["perception"] = level.name
        self.info["plant"] = self.plant.name
        if not self.plant.ideal:
            self.info["plant_draws"] = {k: np.asarray(v).round(6).tolist()
                                        for k, v in self.plant_draws.items()}
        self.info["perception_error"] = {f: [float(v) for v in e]
                                         for f, e in self.perception_error.items()}
        self.build_time = time.perf_counter() - t0

    # -- to be defined by the skills -------------------------------------------------------
    @abstractmethod
    def build(self, spec: mujoco.MjSpec) -> None:
        ...

    @abstractmethod
    def start_pose(self) -> np.ndarray:
        """Nominal TCP pose at the start of the skill (before the start jitter)."""
        ...

    @abstractmethod
    def part_poses(self) -> dict[str, np.ndarray]:
        """Current true poses (7) of the parts and fixtures, by name."""
        ...

    @abstractmethod
    def true_frames(self) -> dict[str, np.ndarray]:
        """The true task frames (paper Table I) as poses: ``robot`` (the TCP at the start) and
        ``object`` and/or ``global``. Only the scene and the oracle use them; the methods are
        given :meth:`frames`."""
        ...

    def frames(self) -> dict[str, np.ndarray]:
        """The task frames as the robot perceives them: :meth:`true_frames` with the trial's
        registration error (:attr:`perception`, :func:`perceive`) on every frame but
        ``robot`` (the robot's own encoders give its start). At the ``exact`` level these are
        the true frames, bit for bit."""
        return {n: perceive(p, self.perception_error[n]) if n in self.perception_error else p
                for n, p in self.true_frames().items()}

    def perception_summary(self) -> dict[str, float]:
        """The registration error of this trial's perceived frames (the skill's Table I frames
        but ``robot``): mean position error [mm] and mean absolute yaw error [deg]."""
        errs = [self.perception_error[n] for n in self.frame_names if n in self.perception_error]
        if not errs:
            return {"perception_pos_mm": 0.0, "perception_yaw_deg": 0.0}
        e = np.array(errs)
        return {"perception_pos_mm": float(1e3 * np.linalg.norm(e[:, :3], axis=1).mean()),
                "perception_yaw_deg": float(np.degrees(np.abs(e[:, 3]).mean()))}

    def _plant_options(self) -> dict:
        return plant_world_options(self.plant, self.plant_draws)

    def _add_payload_model(self) -> None:
        """The controller's estimate of the held part (:attr:`held_part`) as a load of its
        model, at plant levels where the part weighs on the arm (see :class:`PlantLevel`)."""
        if not self.plant.payload_model or self.held_part is None:
            return
        m, d = self.model, self.data
        bid = m.body(self.held_part).id
        mujoco.mj_forward(m, d)
        tcp = m.body(TCP_BODY).id
        R_tcp = d.xmat[tcp].reshape(3, 3)
        mass = float(m.body_subtreemass[bid])
        com = R_tcp.T @ (d.subtree_com[bid] - d.xpos[tcp])  # true centre, TCP axes
        R_part = R_tcp.T @ d.ximat[bid].reshape(3, 3)
        inertia = R_part @ np.diag(m.body_inertia[bid]) @ R_part.T  # the part's own body
        draws = self.plant_draws
        est_mass = mass * max(0.0, 1.0 + float(draws["payload_mass"][0]))
        self.world.kinematics.add_payload(est_mass, com + draws["payload_com"], inertia)
        self.info["payload_true"] = {"mass": round(mass, 6), "com": com.round(6).tolist()}
        self.info["payload_model"] = {"mass": round(est_mass, 6),
                                      "com": (com + draws["payload_com"]).round(6).tolist()}

    @abstractmethod
    def check(self) -> tuple[bool, str, dict]:
        """``(success, reason, metrics)``: reason ``"success"`` or a named failure."""
        ...

    def _resolve(self) -> None:
        """Look up ids of the compiled model (after ``build``)."""

    # -- part poses beyond the randomisation (``part_offset``) -------------------------------
    def _offset_fixture(self, spec: mujoco.MjSpec, offset: tuple[float, float, float]) -> None:
        """Move the skill's fixture body (:data:`MOVABLE_FIXTURES`, with everything built on
        it) by ``offset = (dx, dy, yaw)``: translated by (dx, dy) [m] in the world and rotated
        by ``yaw`` [rad] about its own vertical axis, on top of the trial's drawn pose."""
        name = MOVABLE_FIXTURES[self.name]
        body = spec.body(name)
        F = self.fixture_pose
        if body is None or not (np.allclose(body.pos, F[:3], atol=1e-12)
                                and np.allclose(body.quat, F[3:], atol=1e-12)):
            raise RuntimeError(f"{self.name}: body {name!r} is not the fixture at "
                               f"fixture_pose; part_offset cannot move it")
        dx, dy, yaw = offset
        moved = pose_from(F[:3] + [dx, dy, 0.0], quat=quat_mul(quat_yaw(yaw), F[3:]))
        body.pos = list(moved[:3])
        body.quat = list(moved[3:])
        self.fixture_pose = moved
        self.info.update({"part_offset_dx": float(dx), "part_offset_dy": float(dy),
                          "part_offset_yaw": float(yaw), "part_offset_body": name})

    def _start_pose_of_trial(self) -> np.ndarray:
        """:meth:`start_pose` of the trial's drawn fixture pose: with a ``part_offset`` the
        robot starts where it starts without it (only the part moves)."""
        if self.part_offset is None:
            return self.start_pose()
        moved = self.fixture_pose
        self.fixture_pose = self.nominal_fixture_pose
        try:
            return self.start_pose()
        finally:
            self.fixture_pose = moved

    def init_monitors(self) -> None:
        """Initialise per-step monitors (after the reset)."""

    def monitor(self, world: World) -> None:
        """Per-step monitor (post-step hook)."""

    # -- shared helpers ---------------------------------------------------------------------
    def _guard(self, world: World) -> None:
        d = world.data
        if not (np.isfinite(d.qpos).all() and np.isfinite(d.qvel).all()):
            raise RuntimeError(f"{self.name}: simulation state is not finite at t={d.time:.4f}")

    def _add_cameras(self, spec: mujoco.MjSpec) -> None:
        """Close-up camera ``closeup`` at :meth:`closeup_target` (set by the skills)."""
        target, eye = self.closeup()
        cam = spec.worldbody.add_camera()
        cam.name = "closeup"
        cam.pos = list(eye)
        cam.quat = look_at_quat(eye, target)
        cam.fovy = 40.0
        wc = spec.worldbody.add_camera()
        wc.name = "workcell"
        wc.pos = [1.55, 0.9, 0.85]
        wc.quat = look_at_quat(wc.pos, [0.4, 0.05, 0.1])
        wc.fovy = 45.0

    def closeup(self) -> tuple[np.ndarray, np.ndarray]:
        """(target, eye) of the close-up camera; default: the assembly area from the front."""
        t = np.array([*self.fixture_pose[:2], P.CASING_TOP + 0.03])
        return t, t + np.array([0.32, -0.22, 0.16])

    def _ik(self, pose: np.ndarray, q_init: np.ndarray) -> np.ndarray:
        """Joint configuration with the TCP at ``pose`` (damped least squares on the
        controller's Pinocchio model, starting from ``q_init``)."""
        kin = self.world.kinematics
        q = np.array(q_init, dtype=float)
        for _ in range(500):
            cur = kin.frame_pose(q)
            e = np.concatenate([pose[:3] - cur[:3], quat_log(quat_mul(pose[3:],
                                                                        quat_conj(cur[3:])))])
            if np.linalg.norm(e[:3]) < 1e-7 and np.linalg.norm(e[3:]) < 1e-6:
                break
            ne = np.linalg.norm(e)
            if ne > 0.05:
                e *= 0.05 / ne
            J = kin.jacobian(q)
            JJt = J @ J.T + 1e-4 * np.eye(6)
            dq = J.T @ np.linalg.solve(JJt, e)
            q = np.clip(q + dq, kin.q_lower + 1e-3, kin.q_upper - 1e-3)
        else:
            raise RuntimeError(f"{self.name}: IK did not converge for the start pose {pose}")
        return q

    def run(self, duration: float | None = None) -> None:
        """Hold the last command for ``duration`` (default :attr:`settle`) seconds."""
        n = int(round((self.settle if duration is None else duration) / self.world.dt))
        self.world.step(n)

    # helpers to query bodies and joints of the compiled model
    def body_pose(self, name: str) -> np.ndarray:
        bid = self.model.body(name).id
        return np.concatenate([self.data.xpos[bid], self.data.xquat[bid]])

    def joint_q(self, name: str) -> float:
        return float(self.data.qpos[self.model.jnt_qposadr[self.model.joint(name).id]])

    def contact_force_between(self, geoms_a: np.ndarray, bodies_b: np.ndarray | None = None):
        """Contact force on the geoms of mask ``geoms_a`` from the bodies of mask ``bodies_b``
        (any body if None): ``(force (3, world, on geoms_a), points (k, 3), normal_sum)``."""
        m, d = self.model, self.data
        total = np.zeros(3)
        if d.ncon == 0:
            return total, np.zeros((0, 3)), 0.0
        g = d.contact.geom
        f6 = np.zeros(6)
        pts = []
        fn = 0.0
        for i in range(d.ncon):
            g1, g2 = g[i]
            in1, in2 = geoms_a[g1], geoms_a[g2]
            if not (in1 or in2):
                continue
            other = g2 if in1 else g1
            if bodies_b is not None and not bodies_b[m.geom_bodyid[other]]:
                continue
            mujoco.mj_contactForce(m, d, i, f6)
            frame = d.contact.frame[i].reshape(3, 3)
            fw = frame.T @ f6[:3]  # force on geom2 from geom1, world
            if in1:
                fw = -fw
            total += fw
            if f6[0] > 0:
                pts.append(d.contact.pos[i].copy())
                fn += f6[0]
        return total, np.array(pts).reshape(-1, 3), fn

    def geom_mask(self, body_names: Sequence[str]) -> np.ndarray:
        """Boolean mask over geoms belonging to the given bodies."""
        ids = {self.model.body(b).id for b in body_names}
        return np.isin(self.model.geom_bodyid, list(ids))

    def body_mask(self, body_names: Sequence[str]) -> np.ndarray:
        mask = np.zeros(self.model.nbody, dtype=bool)
        for b in body_names:
            mask[self.model.body(b).id] = True
        return mask

    def robot_body_mask(self) -> np.ndarray:
        """Mask of the robot's bodies (the subtree of ``panda_link0``, incl. held parts)."""
        return subtree_mask(self.model, self.model.body("panda_link0").id)

    def hand_attach(self, spec: mujoco.MjSpec, name: str, pose_in_tcp: np.ndarray):
        """A part body rigidly held in the hand (child of the TCP body, gravity compensated)."""
        tcp = spec.body(TCP_BODY)
        b = tcp.add_body()
        b.name = name
        b.pos = list(pose_in_tcp[:3])
        b.quat = list(pose_in_tcp[3:])
        # ideal plant: the weight compensated exactly; otherwise it weighs on the arm and the
        # controller carries an estimate (Task._add_payload_model)
        b.gravcomp = 0.0 if self.plant.payload_model else 1.0
        self.held_part = name
        return b

    def result_record(self, success: bool, reason: str, metrics: dict) -> dict:
        return {"skill": self.name, "seed": self.seed, "success": bool(success),
                "reason": reason, **{f"m_{k}": v for k, v in metrics.items()}}


# ------------------------------------------------------------------------------------------
# Builders of the motor's parts and fixtures (shared by the scenes)
# ------------------------------------------------------------------------------------------
def fixture_body(spec: mujoco.MjSpec, name: str, pose: np.ndarray):
    """A static body (no joint, welded to the world) at ``pose``: parent of the fixture's geoms
    and of its sliding elements (whose contacts with it MuJoCo then filters)."""
    b = spec.worldbody.add_body()
    b.name = name
    b.pos = list(pose[:3])
    b.quat = list(pose[3:])
    return b


def build_casing_block(fx, mu: float, *, column: float = 0.022, column_top: float | None = None,
                       rgba=DARK) -> None:
    """The motor casing (footprint ``MOTOR_BASE_SIZE``, top at ``CASING_TOP``) as four boxes
    around a free central square column of half width ``column`` (filled by the caller up to
    ``column_top``, default: nothing)."""
    hx, hy = 0.5 * P.MOTOR_BASE_SIZE[0], 0.5 * P.MOTOR_BASE_SIZE[1]
    zc = P.CASING_TOP
    sx, sy = (0.5 * (hx - column), hy, 0.5 * zc), (column, 0.5 * (hy - column), 0.5 * zc)
    add_box(fx, "casing_px", sx, (0.5 * (hx + column), 0, 0.5 * zc), rgba=rgba, friction=mu)
    add_box(fx, "casing_nx", sx, (-0.5 * (hx + column), 0, 0.5 * zc), rgba=rgba, friction=mu)
    add_box(fx, "casing_py", sy, (0, 0.5 * (hy + column), 0.5 * zc), rgba=rgba, friction=mu)
    add_box(fx, "casing_ny", (column, 0.5 * (hy - column), 0.5 * zc),
            (0, -0.5 * (hy + column), 0.5 * zc), rgba=rgba, friction=mu)
    if column_top is not None:
        add_box(fx, "casing_column", (column, column, 0.5 * column_top), (0, 0, 0.5 * column_top),
                rgba=rgba, friction=mu)


def build_hole(fx, mu: float, click_force: float):
    """The shaft's hole in the casing (1 mm diametral clearance, 12-gon of boxes, 45 deg chamfer)
    with the click plunger at its bottom. Returns the plunger's joint name."""
    zc = P.CASING_TOP
    bottom = zc - P.HOLE_DEPTH
    plunger_h = 0.006
    floor = bottom - plunger_h - P.SHAFT_CLICK_TRAVEL - 0.001
    build_casing_block(fx, mu, column_top=floor)
    add_ring(fx, "hole_wall", P.HOLE_RADIUS, 0.031, floor, zc - P.HOLE_CHAMFER, P.HOLE_SIDES,
             rgba=STEEL, friction=mu)
    add_chamfer_ring(fx, "hole_chamfer", P.HOLE_RADIUS, P.HOLE_CHAMFER, zc, P.HOLE_SIDES,
                     rgba=STEEL, friction=mu)
    add_ring(fx, "hole_collar", P.HOLE_RADIUS + P.HOLE_CHAMFER, 0.031, zc - P.HOLE_CHAMFER, zc,
             P.HOLE_SIDES, rgba=STEEL, friction=mu)
    b, _ = add_slider(fx, "plunger", (0, 0, bottom - 0.5 * plunger_h),
                      travel=P.SHAFT_CLICK_TRAVEL, frictionloss=click_force, mass=P.PLUNGER_MASS)
    add_box(b, "plunger_geom", (0.006, 0.006, 0.5 * plunger_h), (0, 0, 0), rgba=RED, friction=mu)
    return "plunger_slide"


def build_static_gear(fx, mu: float, z0: float) -> None:
    """The mounted gear as a fixture (bore of radius ``GEAR_BORE_RADIUS`` from boxes; disc, hub
    and teeth for the eye) with its bottom at ``z0`` (fixture frame)."""
    zt = z0 + P.GEAR_HEIGHT
    add_ring(fx, "gear_bore", P.GEAR_BORE_RADIUS, P.GEAR_HUB_RADIUS + 0.004, z0, zt, 12,
             rgba=GEAR_RGBA, friction=mu)
    gear_looks(fx, z0, bore=True)


def gear_looks(body, z0: float, bore: bool) -> None:
    """Visual-only gear disc, hub and 30 teeth (origin: axis at the disc bottom ``z0``)."""
    dh = P.GEAR_DISC_HEIGHT
    r_in = P.GEAR_HUB_RADIUS + 0.003 if bore else 0.0
    if bore:
        add_ring(body, "gear_disc_v", r_in, P.GEAR_RADIUS - 0.004, z0, z0 + dh, 24,
                 rgba=GEAR_RGBA, collide=False)
    n = 30
    for i in range(n):
        a = 2 * math.pi * i / n
        r = P.GEAR_RADIUS - 0.0025
        add_box(body, f"gear_tooth{i}", (0.0025, 0.0028, 0.5 * dh),
                (r * math.cos(a), r * math.sin(a), z0 + 0.5 * dh), quat=quat_yaw(a),
                rgba=GEAR_RGBA, collide=False)


def build_gear_geoms(body, mu: float, mass: float = P.GEAR_MASS) -> None:
    """Geoms of the movable gear (origin on the axis at the disc bottom, z up): disc, hub and
    the metal key underneath at ``x = GEAR_KEY_X``."""
    dh, hh = P.GEAR_DISC_HEIGHT, P.GEAR_HEIGHT - P.GEAR_DISC_HEIGHT
    add_box(body, "gear_disc", (P.GEAR_RADIUS - 0.004, 0.5 * dh), (0, 0, 0.5 * dh),
            geomtype=CYLINDER, rgba=GEAR_RGBA, friction=mu, mass=0.75 * mass)
    add_box(body, "gear_hub", (P.GEAR_HUB_RADIUS, 0.5 * hh), (0, 0, dh + 0.5 * hh),
            geomtype=CYLINDER, rgba=GEAR_RGBA, friction=mu, mass=0.15 * mass)
    kx, ky, kz = P.GEAR_KEY_SIZE
    add_box(body, "gear_key", (0.5 * kx, 0.5 * ky, 0.5 * kz), (P.GEAR_KEY_X, 0, -0.5 * kz),
            rgba=STEEL, friction=mu, mass=0.1 * mass)
    add_box(body, "gear_bore_v", (P.GEAR_BORE_RADIUS, 0.0005), (0, 0, P.GEAR_HEIGHT + 0.0003),
            geomtype=CYLINDER, rgba=DARK, collide=False)
    gear_looks(body, 0.0, bore=False)


def build_shaft_geoms(body, mu: float, mass: float = P.SHAFT_MASS) -> None:
    """The drive shaft (origin at its bottom tip, z along the shaft): a capsule."""
    r = P.SHAFT_RADIUS
    add_box(body, "shaft_geom", (r, 0.5 * P.SHAFT_LENGTH - r), (0, 0, 0.5 * P.SHAFT_LENGTH),
            geomtype=CAPSULE, rgba=STEEL, friction=mu, mass=mass)


def quat_chamfer(yaw: float) -> np.ndarray:
    """Orientation of a chamfer bar: local x radial at angle ``yaw`` about z, turned 45 deg
    about that radial axis (its square section then stands on a corner: a 45 deg roof)."""
    c, s = math.cos(math.pi / 8), math.sin(math.pi / 8)
    return quat_mul(quat_yaw(yaw), np.array([c, s, 0.0, 0.0]))


def add_chamfered_rib(body, name: str, angle: float, z0: float, ridge: float, mu: float,
                      mass: float | None = None) -> None:
    """One of the shaft's ribs (inline teeth) at ``angle``: radii 6 mm - ``PEG_RIB_OUTER``,
    straight from ``z0`` up to the foot of its chamfered end, a 45 deg roof (a square bar on
    its corner, MuJoCo has no wedge) with the ridge at ``ridge``."""
    r0, r1 = 0.006, P.PEG_RIB_OUTER
    w, h = P.PEG_RIB_HALF_WIDTH, P.PEG_RIB_ROOF
    rc = 0.5 * (r0 + r1)
    c, s = rc * math.cos(angle), rc * math.sin(angle)
    z1 = ridge - h
    m = None if mass is None else 0.9 * mass
    add_box(body, name, (0.5 * (r1 - r0), w, 0.5 * (z1 - z0)), (c, s, 0.5 * (z0 + z1)),
            quat=quat_yaw(angle), rgba=STEEL, friction=mu, mass=m)
    add_box(body, f"{name}_roof", (0.5 * (r1 - r0), h / math.sqrt(2), h / math.sqrt(2)),
            (c, s, z1), quat=quat_chamfer(angle), rgba=STEEL, friction=mu,
            mass=None if mass is None else 0.1 * mass)


def build_peg_geoms(body, mu: float, mass: float = P.PEG_MASS) -> None:
    """The peg (sleeve; origin on its axis at the bottom, z up): a 16-gon wall of boxes and
    ``PEG_N_KEYS`` inward keys along the lower ``PEG_KEY_HEIGHT`` at angles ``k 90 deg``."""
    n = P.PEG_N_WALL
    m_wall = 0.8 * mass / n
    add_ring(body, "peg_wall", P.PEG_WALL_INNER, P.PEG_OUTER_RADIUS, 0.0, P.PEG_LENGTH, n,
             rgba=BLUE, friction=mu, mass=m_wall)
    w, h = P.PEG_KEY_HALF_WIDTH, P.PEG_KEY_ROOF
    m_key = 0.2 * mass / P.PEG_N_KEYS
    for k in range(P.PEG_N_KEYS):
        a = 2 * math.pi * k / P.PEG_N_KEYS
        r0, r1 = P.PEG_KEY_INNER, P.PEG_WALL_INNER + 0.0005
        rc = 0.5 * (r0 + r1)
        c, s = rc * math.cos(a), rc * math.sin(a)
        add_box(body, f"peg_key{k}", (0.5 * (r1 - r0), w, 0.5 * (P.PEG_KEY_HEIGHT - h)),
                (c, s, 0.5 * (P.PEG_KEY_HEIGHT + h)), quat=quat_yaw(a), rgba=BLUE, friction=mu,
                mass=0.8 * m_key)
        # the chamfered end: a square bar turned 45 deg about the radial axis, its lower half
        # a roof pointing down, the ridge at the peg's bottom (z = 0)
        add_box(body, f"peg_key{k}_roof", (0.5 * (r1 - r0), h / math.sqrt(2), h / math.sqrt(2)),
                (c, s, h), quat=quat_chamfer(a), rgba=BLUE, friction=mu,
                mass=0.2 * m_key)


def hand_pose_in_tcp(depth: float, yaw: float = 0.0, dx: float = 0.0, dy: float = 0.0):
    """Pose in the TCP frame of a part held upright (part z up = TCP -z) whose origin is
    ``depth`` below the TCP along the hand axis, rotated by ``yaw`` about its own axis."""
    R = np.diag([1.0, -1.0, -1.0]) @ quat_to_matrix(quat_yaw(yaw))
    return pose_from([dx, dy, depth], R)
