"""The simulated workcell: a MuJoCo world with the Panda, its impedance controller and wrist sensor.

:class:`World` is the small interface through which everything above ``lfd.sim`` talks to the
robot (observe, perceive frames; command pose, twist, acceleration, stiffness, damping), so that
the same skill code could drive a real Franka:

- :meth:`World.observe` -> :class:`Observation`: TCP pose (7), twist (6, world), wrench (6,
  world), joint state, gripper width, time;
- :meth:`World.command`: desired pose, twist, acceleration, stiffness ``K`` (and optionally
  damping ``D``; by default the controller's one damping rule, modal critical damping w.r.t.
  its model's task inertia) of the Cartesian impedance controller (paper eq. 3 / eq. 8,
  :mod:`lfd.sim.impedance`);
- :meth:`World.step`, :meth:`World.reset`, :meth:`World.set_gripper`, :meth:`World.set_teaching`
  (kinesthetic teaching: gravity compensation) and :meth:`World.apply_tcp_wrench` (an external
  push / the simulated teacher's hand).

A world is built from any ``MjSpec`` / MJCF that contains the robot of
:func:`lfd.sim.robot.panda_spec` (found by name, with an optional attachment ``prefix``):
:meth:`World.from_spec`, :meth:`World.from_xml`, or :meth:`World.empty` (floor + table +
robot, :func:`workcell_spec`). Task scenes add their parts to :func:`workcell_spec` (or to any
spec with :func:`lfd.sim.robot.attach_panda`).

Physics (:func:`configure_physics`; the book's Implementation notes, "Physics and contacts"):
timestep 1 ms, ``implicitfast``, elliptic friction cones, ``impratio = 10``. The controller runs
at the physics rate.

What the robot reports, as a real Franka would:

- the TCP pose and twist are the forward kinematics of the controller's Pinocchio model at the
  measured joint state (identical to MuJoCo's to ~1e-15 unless a model mismatch is introduced;
  :meth:`World.tcp_pose_true` gives MuJoCo's);
- the wrench is a calibrated wrist F/T sensor: the MuJoCo ``force``/``torque`` sensors at the
  flange (hand side only), rotated to the world frame, the tool's gravity removed (mass and
  centre of mass of the hand subtree), the torque referred to the TCP point, low-pass filtered
  (first order, cutoff ``ft_cutoff`` = 100 Hz by default, ``alpha = 1 - exp(-2 pi fc dt)`` per
  1 kHz sample) and optionally noisy. The sign is the force/torque that the ENVIRONMENT exerts on
  the tool (the book's Implementation notes, "Conventions"; the filter: "The wrist force/torque
  sensor"). As on a real sensor, inertial forces of the tool (0.76 kg times its acceleration) are
  not removed, and a grasped part's weight is measured (use :meth:`World.tare_ft` to zero the
  sensor).
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Sequence
from dataclasses import dataclass

import mujoco
import numba
import numpy as np
import pinocchio as pin

from lfd.sim.impedance import CartesianImpedanceController
from lfd.sim.robot import (
    ARM_JOINTS,
    EMPTY_PREFIX_WARNING,
    FINGER_JOINTS,
    FLANGE_BODY,
    FT_FORCE_SENSOR,
    FT_SITE,
    FT_TORQUE_SENSOR,
    GRASP_FORCE_MAX,
    GRIPPER_ACTUATOR,
    GRIPPER_MAX_WIDTH,
    HAND_BODY,
    Q_HOME,
    ROOT_BODY,
    TCP_BODY,
    TCP_SITE,
    JointFriction,
    PinocchioPanda,
    attach_panda,
    panda_spec,
    pose_from_homogeneous,
)

__all__ = [
    "FT_CUTOFF_HZ",
    "TABLE_HEIGHT",
    "TABLE_TOP_Z",
    "Observation",
    "World",
    "configure_physics",
    "ft_sample",
    "look_at_quat",
    "workcell_spec",
]

FT_CUTOFF_HZ = 100.0
"""Default cutoff of the F/T sensor's first-order low-pass filter [Hz]."""
TABLE_TOP_Z = 0.0
"""Height of the table surface in the world frame [m]; the robot base stands on it at the
origin, so world frame = robot base frame = table surface."""
TABLE_HEIGHT = 0.75
"""Distance from the table top down to the floor [m]."""
TABLE_SIZE = (1.4, 1.2, 0.05)
"""Table top (x, y, thickness) [m]; x spans [-0.35, 1.05], y spans [-0.6, 0.6]."""


def configure_physics(spec: mujoco.MjSpec) -> mujoco.MjSpec:
    """Set the workcell's physics options on ``spec`` (in place; returned for chaining).

    timestep 1e-3 s, ``implicitfast`` integrator, elliptic friction cones, ``impratio = 10``
    (these gave physical insertion with 1 mm clearance; the book's Implementation notes,
    "Physics and contacts"). Other options (e.g. ``noslip_iterations``) are left to the scene.
    """
    spec.option.timestep = 1e-3
    spec.option.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    spec.option.cone = mujoco.mjtCone.mjCONE_ELLIPTIC
    spec.option.impratio = 10.0
    return spec


def look_at_quat(eye, target) -> np.ndarray:
    """Quaternion (w,x,y,z) of a MuJoCo camera at ``eye`` looking at ``target`` (z up)."""
    eye, target = np.asarray(eye, float), np.asarray(target, float)
    back = eye - target
    back /= np.linalg.norm(back)
    right = np.cross([0.0, 0.0, 1.0], back)
    right /= np.linalg.norm(right)
    up = np.cross(back, right)
    R = np.column_stack([right, up, back])  # camera looks along its -z
    q = np.zeros(4)
    mujoco.mju_mat2Quat(q, R.ravel())
    return q


def workcell_spec(
    base_pose: Sequence[float] | np.ndarray | None = None,
    robot: bool = True,
    prefix: str = "",
) -> mujoco.MjSpec:
    """The empty workcell: floor, table, lights, a camera, and (by default) the Panda on the table.

    The table surface is at :data:`TABLE_TOP_Z` = 0; ``base_pose`` places ``panda_link0``
    (default: the origin, on the table). Physics options are set (:func:`configure_physics`).
    Task scenes add their parts to the returned spec (static fixtures to ``spec.worldbody``).
    Table and floor have MuJoCo's default ``contype = conaffinity = 1`` and friction 1.
    """
    if robot and not prefix:
        # Build the cell into the robot's own spec: no attachment (MuJoCo warns about attaching
        # with an empty prefix) and the robot's names stay as in the URDF.
        spec = panda_spec(base_pose)
    else:
        spec = mujoco.MjSpec()
    spec.modelname = "lfd_workcell"
    configure_physics(spec)
    spec.visual.global_.offwidth = 1280
    spec.visual.global_.offheight = 960
    wb = spec.worldbody

    floor = wb.add_geom()
    floor.name = "floor"
    floor.type = mujoco.mjtGeom.mjGEOM_PLANE
    floor.size = [3.0, 3.0, 0.05]
    floor.pos = [0.0, 0.0, TABLE_TOP_Z - TABLE_HEIGHT]
    floor.rgba = [0.55, 0.57, 0.6, 1.0]

    tx, ty, tz = TABLE_SIZE
    x0 = -0.35
    table = wb.add_geom()
    table.name = "table"
    table.type = mujoco.mjtGeom.mjGEOM_BOX
    table.size = [tx / 2, ty / 2, tz / 2]
    table.pos = [x0 + tx / 2, 0.0, TABLE_TOP_Z - tz / 2]
    table.rgba = [0.62, 0.5, 0.38, 1.0]
    for i, (sx, sy) in enumerate(((1, 1), (1, -1), (-1, 1), (-1, -1))):
        leg = wb.add_geom()
        leg.name = f"table_leg{i}"
        leg.type = mujoco.mjtGeom.mjGEOM_BOX
        leg.size = [0.03, 0.03, (TABLE_HEIGHT - tz) / 2]
        leg.pos = [
            x0 + tx / 2 + sx * (tx / 2 - 0.06),
            sy * (ty / 2 - 0.06),
            TABLE_TOP_Z - tz - (TABLE_HEIGHT - tz) / 2,
        ]
        leg.contype = 0
        leg.conaffinity = 0
        leg.rgba = [0.3, 0.3, 0.32, 1.0]

    for pos, diffuse in (((0.4, -1.0, 2.5), 0.6), ((0.4, 1.0, 2.5), 0.4)):
        light = wb.add_light()
        light.pos = list(pos)
        light.dir = list(-np.asarray(pos) / np.linalg.norm(pos))
        light.diffuse = [diffuse] * 3
        light.castshadow = True
    cam = wb.add_camera()
    cam.name = "overview"
    cam.pos = [1.6, -1.1, 0.9]
    cam.quat = look_at_quat(cam.pos, [0.45, 0.0, 0.2])
    cam.fovy = 45.0

    if robot and prefix:
        attach_panda(spec, base_pose=base_pose, prefix=prefix)
    return spec


@dataclass(frozen=True)
class Observation:
    """What the robot reports at ``time`` (all world frame; see the module docstring).

    tcp_pose: (7,) ``[x, y, z, qw, qx, qy, qz]``; tcp_twist: (6,) linear [m/s], angular [rad/s];
    wrench: (6,) force [N], torque about the TCP [Nm] exerted by the environment on the tool,
    calibrated and filtered; q, qd: (7,) arm joints; gripper_width: finger opening [m];
    tau: (7,) last commanded joint torques [Nm].
    """

    time: float
    tcp_pose: np.ndarray
    tcp_twist: np.ndarray
    wrench: np.ndarray
    q: np.ndarray
    qd: np.ndarray
    gripper_width: float
    tau: np.ndarray


@numba.njit(cache=True)
def ft_sample(
    sensordata,
    fadr,
    tadr,
    site_xmat,
    site_xpos,
    sid,
    tid,
    subtree_com,
    hid,
    mass,
    gravity,
    noise,
    alpha,
    bias,
    state,
):  # pragma: no cover - numba
    """One 1 kHz sample of the calibrated wrist sensor, low-pass filtered into ``state`` (6).

    MuJoCo's force/torque sensors give the wrench that the flange exerts on the hand subtree,
    about the site, in the site frame. Quasi-statically the environment's wrench on the tool is
    f = -f_s - m g and tau_s' = -tau_s - (c - p_s) x m g (about the sensor); then referred to the
    TCP point: tau = tau_s' - (p_tcp - p_s) x f.
    """
    R = site_xmat[sid]
    f = np.empty(3)
    t = np.empty(3)
    for i in range(3):
        f[i] = (
            -(
                R[3 * i] * sensordata[fadr]
                + R[3 * i + 1] * sensordata[fadr + 1]
                + R[3 * i + 2] * sensordata[fadr + 2]
            )
            - mass * gravity[i]
        )
        t[i] = -(
            R[3 * i] * sensordata[tadr]
            + R[3 * i + 1] * sensordata[tadr + 1]
            + R[3 * i + 2] * sensordata[tadr + 2]
        )
    c0 = subtree_com[hid, 0] - site_xpos[sid, 0]
    c1 = subtree_com[hid, 1] - site_xpos[sid, 1]
    c2 = subtree_com[hid, 2] - site_xpos[sid, 2]
    g0, g1, g2 = mass * gravity[0], mass * gravity[1], mass * gravity[2]
    t[0] -= c1 * g2 - c2 * g1
    t[1] -= c2 * g0 - c0 * g2
    t[2] -= c0 * g1 - c1 * g0
    r0 = site_xpos[tid, 0] - site_xpos[sid, 0]
    r1 = site_xpos[tid, 1] - site_xpos[sid, 1]
    r2 = site_xpos[tid, 2] - site_xpos[sid, 2]
    t[0] -= r1 * f[2] - r2 * f[1]
    t[1] -= r2 * f[0] - r0 * f[2]
    t[2] -= r0 * f[1] - r1 * f[0]
    for i in range(3):
        state[i] += alpha * (f[i] + noise[i] - bias[i] - state[i])
        state[3 + i] += alpha * (t[i] + noise[3 + i] - bias[3 + i] - state[3 + i])


class World:
    """A MuJoCo workcell with the Panda driven by the Cartesian impedance controller.

    Build it with :meth:`from_spec`, :meth:`from_xml` or :meth:`empty`; the constructor takes a
    compiled ``MjModel`` whose physics options are used as they are.

    Parameters
    ----------
    model:
        A compiled model containing the robot of :func:`lfd.sim.robot.panda_spec`.
    prefix:
        Name prefix the robot was attached with.
    ft_cutoff:
        Cutoff frequency of the F/T low-pass filter [Hz] (default :data:`FT_CUTOFF_HZ`).
    ft_noise:
        Standard deviations (force [N], torque [Nm]) of white noise on the filtered F/T output.
        It is injected on every 1 kHz sample before the filter, scaled by
        ``sqrt((2 - alpha) / alpha)`` so that the OUTPUT has these standard deviations.
    seed:
        Seed (or ``numpy.random.Generator``) of the sensor noise.
    kinematics:
        The controller's model; default: :class:`PinocchioPanda` from the URDF with the base pose
        and gravity of ``model`` (pass another one to study model mismatch).
    plant_friction:
        Joint friction of the plant beyond the model's (:class:`lfd.sim.robot.JointFriction`,
        the plant levels of :data:`lfd.sim.tasks.params.PLANT`): ``-tau_f(qdot)`` written to the
        arm joints' ``qfrc_applied`` before every step, from that step's joint velocities.
        ``None`` (default): none, and ``qfrc_applied`` is left alone.
    **controller:
        Keyword arguments of :class:`lfd.sim.impedance.CartesianImpedanceController`.

    The world starts reset to :data:`lfd.sim.robot.Q_HOME`, gripper open, holding the pose.
    """

    def __init__(
        self,
        model: mujoco.MjModel,
        *,
        prefix: str = "",
        ft_cutoff: float = FT_CUTOFF_HZ,
        ft_noise: tuple[float, float] = (0.0, 0.0),
        seed: int | np.random.Generator | None = None,
        kinematics: PinocchioPanda | None = None,
        plant_friction: JointFriction | None = None,
        **controller,
    ) -> None:
        self.model = model
        self.data = mujoco.MjData(model)
        self.prefix = prefix
        m, d = model, self.data
        self.dt = float(m.opt.timestep)

        def _id(obj, name):
            i = mujoco.mj_name2id(m, obj, prefix + name)
            if i < 0:
                raise ValueError(
                    f"robot element {prefix + name!r} ({obj.name}) not found in the model; "
                    f"was the robot attached with prefix={prefix!r}?"
                )
            return i

        jids = [_id(mujoco.mjtObj.mjOBJ_JOINT, n) for n in ARM_JOINTS]
        qadr = np.array([m.jnt_qposadr[j] for j in jids])
        vadr = np.array([m.jnt_dofadr[j] for j in jids])
        aids = np.array([_id(mujoco.mjtObj.mjOBJ_ACTUATOR, n) for n in ARM_JOINTS])
        self._qadr, self._vadr, self._aids = qadr, vadr, aids
        self._qs = self._as_slice(qadr)
        self._vs = self._as_slice(vadr)
        self._acts = self._as_slice(aids)
        self._finger_qadr = np.array(
            [m.jnt_qposadr[_id(mujoco.mjtObj.mjOBJ_JOINT, n)] for n in FINGER_JOINTS]
        )
        self._finger_vadr = np.array(
            [m.jnt_dofadr[_id(mujoco.mjtObj.mjOBJ_JOINT, n)] for n in FINGER_JOINTS]
        )
        self._grip = _id(mujoco.mjtObj.mjOBJ_ACTUATOR, GRIPPER_ACTUATOR)
        self._tcp_site = _id(mujoco.mjtObj.mjOBJ_SITE, TCP_SITE)
        self._ft_site = _id(mujoco.mjtObj.mjOBJ_SITE, FT_SITE)
        self._tcp_body = _id(mujoco.mjtObj.mjOBJ_BODY, TCP_BODY)
        self._flange_body = _id(mujoco.mjtObj.mjOBJ_BODY, FLANGE_BODY)
        self._hand_body = _id(mujoco.mjtObj.mjOBJ_BODY, HAND_BODY)
        root = _id(mujoco.mjtObj.mjOBJ_BODY, ROOT_BODY)
        if m.body_weldid[root] != 0:
            raise ValueError(
                f"{prefix + ROOT_BODY!r} must be welded to the world (no joints above it)"
            )
        fs = _id(mujoco.mjtObj.mjOBJ_SENSOR, FT_FORCE_SENSOR)
        ts = _id(mujoco.mjtObj.mjOBJ_SENSOR, FT_TORQUE_SENSOR)
        self._fadr, self._tadr = int(m.sensor_adr[fs]), int(m.sensor_adr[ts])
        self._tool_mass = float(m.body_subtreemass[self._hand_body])
        self._gravity = m.opt.gravity.copy()

        # Base pose of the robot as compiled (frames, attachment), for the controller's model.
        mujoco.mj_kinematics(m, d)
        base = np.concatenate([d.xpos[root], d.xquat[root]])
        self.base_pose = base
        self.kinematics = (
            kinematics
            if kinematics is not None
            else PinocchioPanda(base_pose=base, gravity=self._gravity)
        )
        self.controller = CartesianImpedanceController(self.kinematics, self.dt, **controller)
        self.plant_friction = plant_friction
        self._fric = np.zeros(7)
        self._obs_data = self.kinematics.model.createData()
        self._obs_frame = self.kinematics.tcp_frame

        # Wrist F/T sensor.
        if not (np.isfinite(ft_cutoff) and ft_cutoff > 0):
            raise ValueError(f"ft_cutoff must be positive, got {ft_cutoff}")
        noise = np.asarray(ft_noise, dtype=float)
        if noise.shape != (2,) or not np.all(np.isfinite(noise)) or np.any(noise < 0):
            raise ValueError(f"ft_noise must be (force_std, torque_std) >= 0, got {ft_noise}")
        self.ft_cutoff = float(ft_cutoff)
        self._alpha = 1.0 - math.exp(-2.0 * math.pi * self.ft_cutoff * self.dt)
        scale = math.sqrt((2.0 - self._alpha) / self._alpha)
        self._noise_std = np.repeat(noise * scale, 3)
        self._noisy = bool(np.any(noise > 0))
        self.rng = seed if isinstance(seed, np.random.Generator) else np.random.default_rng(seed)
        self._noise = np.zeros(6)
        self._ft_state = np.zeros(6)
        self._ft_bias = np.zeros(6)

        # External wrench at the TCP.
        self._ext = np.zeros(6)
        self._ext_active = False
        self._ext_sensed = True
        # Views into MjData's buffers (they never move), to keep the 1 kHz loop lean.
        self._sensordata = d.sensordata
        self._site_xmat = d.site_xmat
        self._site_xpos = d.site_xpos
        self._subtree_com = d.subtree_com
        contiguous = all(isinstance(x, slice) for x in (self._qs, self._vs, self._acts))
        self._views = (
            (d.qpos[self._qs], d.qvel[self._vs], d.ctrl[self._acts]) if contiguous else None
        )
        self.reset()

    @staticmethod
    def _as_slice(idx: np.ndarray):
        if np.all(np.diff(idx) == 1):
            return slice(int(idx[0]), int(idx[-1]) + 1)
        return idx

    # -- construction -------------------------------------------------------------------

    @classmethod
    def from_spec(cls, spec: mujoco.MjSpec, *, physics: bool = True, **kwargs) -> World:
        """Compile ``spec`` (after :func:`configure_physics` unless ``physics=False``) into a world.

        Attach the robot to the spec directly (not through XML) to keep the URDF's exact values.
        """
        if physics:
            configure_physics(spec)
        with warnings.catch_warnings():
            # See lfd.sim.robot.attach_panda: the robot attached without prefix is intended.
            warnings.filterwarnings("ignore", message=EMPTY_PREFIX_WARNING, category=UserWarning)
            model = spec.compile()
        return cls(model, **kwargs)

    @classmethod
    def from_xml(cls, xml: str, *, physics: bool = True, **kwargs) -> World:
        """A world from an MJCF string (e.g. a saved scene); see :meth:`from_spec`.

        MuJoCo's XML writer rounds to 6 significant digits, so the robot of a saved scene
        differs from the controller's URDF model at the ~1e-6 relative level (a tiny model
        mismatch); prefer :meth:`from_spec` with the spec.
        """
        return cls.from_spec(mujoco.MjSpec.from_string(xml), physics=physics, **kwargs)

    @classmethod
    def empty(cls, base_pose: Sequence[float] | np.ndarray | None = None, **kwargs) -> World:
        """The robot alone in the empty workcell (:func:`workcell_spec`)."""
        return cls.from_spec(workcell_spec(base_pose=base_pose), **kwargs)

    # -- state --------------------------------------------------------------------------

    @property
    def time(self) -> float:
        return float(self.data.time)

    @property
    def q(self) -> np.ndarray:
        return self.data.qpos[self._qs].copy()

    @property
    def qd(self) -> np.ndarray:
        return self.data.qvel[self._vs].copy()

    @property
    def gripper_width(self) -> float:
        return float(self.data.qpos[self._finger_qadr].sum())

    def observe(self) -> Observation:
        """The robot's report now (see :class:`Observation` and the module docstring)."""
        d = self.data
        q = d.qpos[self._qs].copy()
        qd = d.qvel[self._vs].copy()
        kin, od, fid = self.kinematics.model, self._obs_data, self._obs_frame
        pin.forwardKinematics(kin, od, q, qd)
        pose = np.empty(7)
        pose_from_homogeneous(pin.updateFramePlacement(kin, od, fid).homogeneous, pose)
        twist = pin.getFrameVelocity(kin, od, fid, pin.LOCAL_WORLD_ALIGNED).vector.copy()
        return Observation(
            time=float(d.time),
            tcp_pose=pose,
            tcp_twist=twist,
            wrench=self._ft_state.copy(),
            q=q,
            qd=qd,
            gripper_width=float(d.qpos[self._finger_qadr].sum()),
            tau=self.controller.last_torque,
        )

    def tcp_pose_true(self) -> np.ndarray:
        """MuJoCo's TCP site pose (ground truth of the simulated world), 7-vector."""
        return self.site_pose(self.prefix + TCP_SITE)

    def site_pose(self, name: str) -> np.ndarray:
        """Pose (7) of a site of the model at the current state (MuJoCo, world frame)."""
        sid = mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_SITE, name)
        if sid < 0:
            raise ValueError(f"no site named {name!r}")
        mujoco.mj_kinematics(self.model, self.data)
        quat = np.zeros(4)
        mujoco.mju_mat2Quat(quat, self.data.site_xmat[sid])
        return np.concatenate([self.data.site_xpos[sid], quat])

    def body_pose(self, name: str) -> np.ndarray:
        """Pose (7) of a body of the model at the current state (MuJoCo, world frame)."""
        bid = mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_BODY, name)
        if bid < 0:
            raise ValueError(f"no body named {name!r}")
        mujoco.mj_kinematics(self.model, self.data)
        return np.concatenate([self.data.xpos[bid], self.data.xquat[bid]])

    # -- commands -----------------------------------------------------------------------

    def command(self, pose, twist=None, accel=None, K=None, D=None) -> None:
        """Impedance target (paper eq. 8): pose ``y*`` (7), twist ``y*'`` and acceleration
        ``y*''`` (6, world; default 0), stiffness ``K`` (6x6 SPD or 6 diagonal; default: keep
        the current one) and damping ``D`` (default: the controller's damping rule, critical
        w.r.t. its model's task inertia, :mod:`lfd.sim.impedance`). Held (zero-order) until the
        next command. Raises ``ValueError`` on bad input and ``RuntimeError`` in teaching
        mode."""
        if self.controller.teaching:
            raise RuntimeError("the robot is in teaching mode: call set_teaching(False) first")
        self.controller.set_target(pose, twist, accel, K, D)

    def hold(self, K=None, D=None) -> None:
        """Command the current TCP pose with zero twist (e.g. after teaching or a reset)."""
        self.controller.set_target(self.observe().tcp_pose, None, None, K, D)

    def set_teaching(self, enabled: bool, damping: float | Sequence[float] = 0.0) -> None:
        """Kinesthetic teaching: gravity compensation (+ ``damping`` [Nm s/rad] * qdot) on/off.

        Switching off makes the robot hold its current pose (:meth:`hold`)."""
        self.controller.set_teaching(enabled, damping)
        if not enabled:
            self.hold()

    def set_nullspace(self, q_null=None, stiffness=None, damping=None) -> None:
        """Null-space posture of the controller (see ``CartesianImpedanceController``)."""
        self.controller.set_nullspace(q_null, stiffness, damping)

    def set_gripper(self, width: float, force: float = GRASP_FORCE_MAX) -> None:
        """Drive the fingers to opening ``width`` [m] in [0, 0.08] with at most ``force`` [N].

        ``force`` (0 < force <= 70 N) limits the actuator; closing on a part (``width`` smaller
        than the part) squeezes it with ``force`` (each finger pushes with ``force``), like the
        Franka hand's ``grasp(width, speed, force)``. The limit is written into this world's
        ``model.actuator_forcerange`` (do not share one ``MjModel`` between worlds)."""
        w = float(width)
        f = float(force)
        if not (math.isfinite(w) and 0.0 <= w <= GRIPPER_MAX_WIDTH):
            raise ValueError(f"gripper width must be in [0, {GRIPPER_MAX_WIDTH}] m, got {width}")
        if not (math.isfinite(f) and 0.0 < f <= GRASP_FORCE_MAX):
            raise ValueError(f"gripper force must be in (0, {GRASP_FORCE_MAX}] N, got {force}")
        self.data.ctrl[self._grip] = w
        self.model.actuator_forcerange[self._grip] = (-f, f)

    def apply_tcp_wrench(self, wrench, below_sensor: bool = True) -> None:
        """Apply an external wrench (6, world: force [N] through the TCP point, torque [Nm]).

        It stays applied until changed (``apply_tcp_wrench(np.zeros(6))`` removes it).
        ``below_sensor=True``: applied to the TCP body, so the wrist sensor measures it (a push on
        the tool). ``below_sensor=False``: applied to the flange (above the sensor) with the same
        line of action, so the sensor does not see it (a teacher's hand on a handle mounted above
        the F/T sensor: the sensor measures only the tool side). In that case the moment
        ``(p_tcp - p_flange) x f`` is recomputed before every step from the kinematics of the
        previous step (1 ms old).
        """
        w = np.asarray(wrench, dtype=float)
        if w.shape != (6,) or not np.all(np.isfinite(w)):
            raise ValueError(f"wrench must be a finite 6-vector, got {wrench!r}")
        xfrc = self.data.xfrc_applied
        xfrc[self._tcp_body] = 0.0
        xfrc[self._flange_body] = 0.0
        self._ext[:] = w
        self._ext_sensed = bool(below_sensor)
        self._ext_active = bool(np.any(w != 0.0))
        if self._ext_active and self._ext_sensed:
            xfrc[self._tcp_body] = w
        elif self._ext_active:
            self._update_flange_wrench()

    def _update_flange_wrench(self) -> None:
        d = self.data
        r = d.site_xpos[self._tcp_site] - d.xipos[self._flange_body]
        f = self._ext[:3]
        x = d.xfrc_applied[self._flange_body]
        x[:3] = f
        x[3:] = self._ext[3:] + np.cross(r, f)

    def tare_ft(self) -> None:
        """Zero the F/T sensor at its current (filtered) reading, as a real sensor's bias reset."""
        self._ft_bias += self._ft_state
        self._ft_state[:] = 0.0

    # -- simulation ---------------------------------------------------------------------

    def reset(
        self,
        q0: Sequence[float] | np.ndarray | None = None,
        gripper_width: float = GRIPPER_MAX_WIDTH,
        keyframe: int | None = None,
    ) -> None:
        """Reset the whole simulation (``mj_resetData``, or a keyframe), put the arm at ``q0``
        (default :data:`Q_HOME`) at rest with the fingers at ``gripper_width``, clear external
        wrenches and the sensor bias, and hold the resulting TCP pose."""
        m, d = self.model, self.data
        q0 = Q_HOME if q0 is None else np.asarray(q0, dtype=float)
        if q0.shape != (7,) or not np.all(np.isfinite(q0)):
            raise ValueError(f"q0 must be a finite 7-vector, got {q0!r}")
        lo, hi = self.kinematics.q_lower, self.kinematics.q_upper
        if np.any(q0 < lo) or np.any(q0 > hi):
            raise ValueError(f"q0 = {q0} outside the joint limits [{lo}, {hi}]")
        if keyframe is None:
            mujoco.mj_resetData(m, d)
        else:
            mujoco.mj_resetDataKeyframe(m, d, keyframe)
        d.qpos[self._qadr] = q0
        d.qvel[self._vadr] = 0.0
        d.qpos[self._finger_qadr] = gripper_width / 2.0
        d.qvel[self._finger_vadr] = 0.0
        self.set_gripper(gripper_width, GRASP_FORCE_MAX)
        self.data.xfrc_applied[:] = 0.0
        self._ext[:] = 0.0
        self._ext_active = False
        self.controller.reset()
        self.controller.set_teaching(False)
        self.hold()
        # Initialise the sensor filter with the reading of the holding robot at rest.
        d.ctrl[self._acts] = self.controller.torque(d.qpos[self._qs], d.qvel[self._vs])
        mujoco.mj_forward(m, d)
        self._ft_bias[:] = 0.0
        self._ft_state[:] = 0.0
        ft_sample(
            d.sensordata,
            self._fadr,
            self._tadr,
            d.site_xmat,
            d.site_xpos,
            self._ft_site,
            self._tcp_site,
            d.subtree_com,
            self._hand_body,
            self._tool_mass,
            self._gravity,
            self._noise,
            1.0,
            self._ft_bias,
            self._ft_state,
        )

    def step(self, n: int = 1) -> None:
        """Advance ``n`` physics steps (1 ms each) with the controller in the loop."""
        m, d = self.model, self.data
        torque = self.controller.torque
        mj_step = mujoco.mj_step
        sens, xmat, xpos, com = (
            self._sensordata,
            self._site_xmat,
            self._site_xpos,
            self._subtree_com,
        )
        fadr, tadr, sid, tid, hid = (
            self._fadr,
            self._tadr,
            self._ft_site,
            self._tcp_site,
            self._hand_body,
        )
        mass, grav, alpha, bias, state = (
            self._tool_mass,
            self._gravity,
            self._alpha,
            self._ft_bias,
            self._ft_state,
        )
        noise = self._noise
        flange_wrench = self._ext_active and not self._ext_sensed
        noisy = self._noisy
        views = self._views
        n = int(n)
        if n < 0:
            raise ValueError(f"n must be >= 0, got {n}")
        t_end = d.time + (n - 0.5) * self.dt
        friction, fric = self.plant_friction, self._fric
        for _ in range(n):
            if views is not None:
                views[2][:] = torque(views[0], views[1])
            else:
                d.ctrl[self._acts] = torque(d.qpos[self._qs], d.qvel[self._vs])
            if friction is not None:
                friction(d.qvel[self._vs], fric)
                d.qfrc_applied[self._vs] = -fric
            if flange_wrench:
                self._update_flange_wrench()
            mj_step(m, d)
            if noisy:
                self.rng.standard_normal(6, out=noise)
                noise *= self._noise_std
            ft_sample(
                sens,
                fadr,
                tadr,
                xmat,
                xpos,
                sid,
                tid,
                com,
                hid,
                mass,
                grav,
                noise,
                alpha,
                bias,
                state,
            )
        if d.time < t_end:
            # MuJoCo resets the data (time = 0) when qpos, qvel or qacc become bad.
            w = d.warning
            kinds = [
                k.name
                for k in (
                    mujoco.mjtWarning.mjWARN_BADQACC,
                    mujoco.mjtWarning.mjWARN_BADQVEL,
                    mujoco.mjtWarning.mjWARN_BADQPOS,
                )
                if w[k].number > 0
            ]
            raise RuntimeError(
                f"the simulation became unstable and MuJoCo reset it ({', '.join(kinds)}) "
                f"between t={t_end - n * self.dt:.4f} s and t={t_end:.4f} s"
            )
