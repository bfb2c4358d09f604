"""The Franka Emika Panda with its hand, in MuJoCo and in Pinocchio, built from ONE URDF.

Both engines load the URDF that ships in the PyPI package ``example-robot-data``
(``cmeel.prefix/share/example-robot-data/robots/panda_description/urdf/panda.urdf``):

- MuJoCo: ``mujoco.MjSpec.from_file`` on the URDF, mesh paths made absolute,
  ``compiler.fusestatic = False`` (keeps ``panda_link8``, ``panda_hand`` and ``panda_hand_tcp``
  as bodies), then :func:`panda_spec` adds torque motors, armature, damping, the wrist
  force/torque sensor, the TCP site and the gripper actuator. This is the *world*.
- Pinocchio: ``pin.buildModelFromUrdf`` on the same file, fingers locked, the same armature and
  base placement, frames for the TCP and the F/T site (:class:`PinocchioPanda`). This is the
  *controller's model of the robot* (paper Sec. IV: ``Lambda(q)`` and ``Omega(q, qdot)`` of eq. 3
  come from a model, not from the world). ``pin.buildModelFromMJCF`` is not used: in pin 4.1 it
  misplaces sites on joint-less bodies and drops the root body pose (the book's Implementation
  notes, "The robot and the controller's model").

With the spec attached directly (not round-tripped through XML, which rounds to 6 significant
digits), poses, Jacobians, joint-space mass matrix (with armature) and bias forces agree between
the two engines to ~1e-14 (``tests/test_sim_robot.py``).

Conventions (the book's Implementation notes, "Conventions"), used everywhere in ``lfd``:

- quaternions are (w, x, y, z); Pinocchio's ``Quaternion.coeffs()`` is (x, y, z, w) and is
  converted only at this boundary, in :func:`se3_to_pose` / :func:`pose_to_se3` (with
  :func:`lfd.manifolds.quat_from_xyzw` / :func:`lfd.manifolds.quat_to_xyzw`);
- a pose is a 7-vector ``[x, y, z, qw, qx, qy, qz]``;
- twists and wrenches are 6-vectors (linear, angular) in the WORLD frame; Jacobians are
  Pinocchio's ``LOCAL_WORLD_ALIGNED`` (world-frame velocity of the frame origin, world angular
  velocity), which equals MuJoCo's ``mj_jacSite``.

Robot parameters added to the URDF (all documented constants of this module):

- :data:`TORQUE_LIMITS` (Franka datasheet, Nm) as motor ``ctrlrange`` and ``forcerange``;
- :data:`ARMATURE` (kg m^2), the reflected rotor inertia of the harmonic-drive joints. The URDF
  has none. We use 0.1 on the four large joints and 0.05 on the three wrist joints: the order of
  magnitude of a rotor inertia times the square of a ~100:1 gear ratio, as in MuJoCo Menagerie's
  Panda (0.1), and it keeps the light wrist links stable at a 1 ms step. The same values are set
  in Pinocchio's ``model.armature`` so that the controller's mass matrix equals the simulated one;
- :data:`JOINT_DAMPING` (Nm s/rad), small viscous joint friction (the URDF's 0.003 is
  negligible). It is NOT in the controller's model, as friction is not on a real robot;
- the hand: two sliding fingers coupled by the URDF's mimic equality (as the Franka hand's
  single motor is coupled mechanically), a fixed tendon ``width = q_f1 + q_f2`` and one position
  actuator on it whose force is limited to :data:`GRASP_FORCE_MAX` (70 N, the Franka hand's
  continuous grasping force). The fingertip ("rubber tip") boxes of the URDF get high friction;
- the wrist F/T sensor: site :data:`FT_SITE` at the flange (origin of ``panda_hand``, axes of the
  hand), with MuJoCo ``force`` and ``torque`` sensors. They measure the interaction between the
  hand subtree (hand, fingers, TCP) and the flange, i.e. only the tool side;
- the TCP site :data:`TCP_SITE` on ``panda_hand_tcp``: 0.1034 m along the hand z-axis, between
  the fingertips (Franka's default end-effector frame).

Self-collisions of the robot are disabled by collision bitmasks (:data:`ROBOT_CONTYPE`,
:data:`ROBOT_CONAFFINITY`): robot geoms collide with any geom whose ``contype`` has bit 0 set
(MuJoCo's default ``contype=conaffinity=1``), but not with each other.
"""

from __future__ import annotations

import importlib.metadata
import math
import pathlib
import warnings
from collections.abc import Sequence
from dataclasses import dataclass
from functools import lru_cache

import mujoco
import numba
import numpy as np
import pinocchio as pin

from lfd._qkernels import mat2quat
from lfd.manifolds import quat_from_xyzw, quat_to_xyzw

__all__ = [
    "ARM_JOINTS",
    "ARMATURE",
    "EMPTY_PREFIX_WARNING",
    "FINGER_JOINTS",
    "FINGER_LOCK",
    "FT_FORCE_SENSOR",
    "FT_SITE",
    "FT_TORQUE_SENSOR",
    "FLANGE_BODY",
    "GRASP_FORCE_MAX",
    "GRIPPER_ACTUATOR",
    "GRIPPER_MAX_WIDTH",
    "GRIPPER_TENDON",
    "HAND_BODY",
    "JOINT_DAMPING",
    "JOINT_FRICTION",
    "JointFriction",
    "PAD_FRICTION",
    "PandaModel",
    "PinocchioPanda",
    "Q_HOME",
    "ROBOT_CONAFFINITY",
    "ROBOT_CONTYPE",
    "ROOT_BODY",
    "TCP_BODY",
    "TCP_OFFSET",
    "TCP_SITE",
    "TORQUE_LIMITS",
    "TORQUE_RATE_LIMIT",
    "attach_panda",
    "check_pose",
    "check_vec",
    "panda_mjcf",
    "panda_spec",
    "panda_urdf_path",
    "pose_from_homogeneous",
    "pose_to_se3",
    "se3_to_pose",
]

# --------------------------------------------------------------------------------------------
# Names and parameters
# --------------------------------------------------------------------------------------------

ARM_JOINTS: tuple[str, ...] = tuple(f"panda_joint{i}" for i in range(1, 8))
"""Names of the 7 arm joints (URDF names, used in both engines)."""
FINGER_JOINTS: tuple[str, str] = ("panda_finger_joint1", "panda_finger_joint2")
"""Names of the two prismatic finger joints (each opens 0..0.04 m)."""
ROOT_BODY = "panda_link0"
"""The robot's base body; it must be welded to the world."""
FLANGE_BODY = "panda_link8"
"""Massless body at the flange, welded to link 7 (above the F/T sensor)."""
HAND_BODY = "panda_hand"
"""The hand, child of the flange; the F/T sensor measures the subtree of this body."""
TCP_BODY = "panda_hand_tcp"
"""Massless body at the TCP, welded to the hand (below the F/T sensor)."""
TCP_SITE = "tcp"
"""Site (MuJoCo) and frame (Pinocchio) of the tool centre point."""
FT_SITE = "ft_sensor"
"""Site (MuJoCo) and frame (Pinocchio) of the wrist force/torque sensor."""
FT_FORCE_SENSOR = "ft_force"
FT_TORQUE_SENSOR = "ft_torque"
GRIPPER_TENDON = "panda_gripper_width"
GRIPPER_ACTUATOR = "panda_gripper"

TORQUE_LIMITS = np.array([87.0, 87.0, 87.0, 87.0, 12.0, 12.0, 12.0])
"""Franka Panda joint torque limits [Nm] (datasheet)."""
TORQUE_RATE_LIMIT = 1000.0
"""Franka Panda joint torque-rate limit [Nm/s] (datasheet; libfranka's ``kMaxTorqueRate``)."""
ARMATURE = np.array([0.1, 0.1, 0.1, 0.1, 0.05, 0.05, 0.05])
"""Reflected rotor inertia per arm joint [kg m^2], set in MuJoCo AND Pinocchio (see module doc)."""
JOINT_DAMPING = np.full(7, 0.1)
"""Viscous joint damping [Nm s/rad] in MuJoCo only (unmodelled friction of the real robot)."""
FINGER_ARMATURE = 0.01
"""Reflected inertia of the finger drive [kg] (the hand's motor and spindle); simulation only."""
FINGER_DAMPING = 0.3
"""Viscous damping of each finger joint [N s/m] (URDF value)."""
GRASP_FORCE_MAX = 70.0
"""Franka hand continuous grasping force [N]: force limit of the gripper actuator."""
GRIPPER_MAX_WIDTH = 0.08
"""Maximum opening of the Franka hand [m] (each finger 0.04 m)."""
GRIPPER_KP = 5000.0
"""Gain of the gripper position servo [N/m of width]: 70 N saturate at 14 mm width error."""
GRIPPER_KV = 500.0
"""Damping of the gripper servo [N s/m]: at the 70 N limit the width changes at <= 0.14 m/s."""
PAD_FRICTION = (1.5, 0.005, 0.0001)
"""Friction (sliding, torsional [m], rolling [m]) of the fingertip pads (rubber). MuJoCo uses
the element-wise maximum of the two geoms' friction (unless ``priority`` differs), so the pads
dominate a grasp; condim 4 (torsional friction) keeps a grasped part from spinning."""
PAD_SOLREF = (0.004, 1.0)
PAD_SOLIMP = (0.95, 0.99, 0.001, 0.5, 2.0)
"""Stiff contact of the fingertip pads (the values of the parts, ``lfd.sim.tasks.params``):
MuJoCo averages the two geoms' solref/solimp (``solmix``), so a grasp is stiff even against a
default-soft part."""
ROBOT_FRICTION = (0.5, 0.005, 0.0001)
"""Friction of the other robot geoms (painted aluminium / plastic housing)."""
FINGER_LOCK = 0.02
"""Finger opening [m] at which the fingers are locked in the controller's Pinocchio model. The
two fingers move symmetrically, so the hand's centre of mass does not depend on it; only the
hand's inertia changes, by at most 2 * 0.015 kg * (0.02 m)^2 = 1.2e-5 kg m^2."""
TCP_OFFSET = np.array([0.0, 0.0, 0.1034])
"""TCP position in the hand frame [m] (``panda_hand_tcp`` of the URDF)."""
Q_HOME = np.array([0.0, -np.pi / 4, 0.0, -3 * np.pi / 4, 0.0, np.pi / 2, np.pi / 4])
"""The ``default`` configuration of the Panda SRDF (hand pointing down)."""
JOINT_FRICTION = np.array([
    [0.54615, 0.87224, 0.64068, 1.2794, 0.83904, 0.30301, 0.56489],  # phi1 [Nm]
    [5.1181, 9.0657, 10.136, 5.5903, 8.3469, 17.133, 10.336],  # phi2 [s/rad]
    [0.039533, 0.025882, -0.04607, 0.036194, 0.026226, -0.021047, 0.0035526],  # phi3 [rad/s]
])
"""Identified joint friction of a real Panda (Gaz, Cognetti, Oliva, Robuffo Giordano, De Luca,
"Dynamic Identification of the Franka Emika Panda Robot With Retrieval of Feasible Parameters
Using Penalty-Based Optimization", IEEE RA-L 4(4), 2019; the values of their published model,
rows ``phi1, phi2, phi3`` per joint): the torque ``tau_f(qdot)`` of :class:`JointFriction` that
the motors spend on friction at the torque interface. Used by the *plant* levels of
:data:`lfd.sim.tasks.params.PLANT`, never by the ``ideal`` plant."""
for _const in (TORQUE_LIMITS, ARMATURE, JOINT_DAMPING, TCP_OFFSET, Q_HOME, JOINT_FRICTION):
    _const.setflags(write=False)  # module constants: read-only
del _const
ROBOT_CONTYPE = 2
ROBOT_CONAFFINITY = 1
ROBOT_RGBA = (0.93, 0.93, 0.93, 1.0)
ROBOT_DARK_RGBA = (0.25, 0.25, 0.27, 1.0)
PAD_RGBA = (0.15, 0.15, 0.15, 1.0)


# --------------------------------------------------------------------------------------------
# Quaternion / pose conventions at the Pinocchio boundary
# --------------------------------------------------------------------------------------------


@numba.njit(cache=True)
def _finite(a) -> bool:  # pragma: no cover - numba
    for x in a:
        if not math.isfinite(x):
            return False
    return True


@numba.njit(cache=True)
def _normalized_pose(p, out) -> float:  # pragma: no cover - numba
    """Copy ``p`` to ``out`` with the quaternion normalised; return the quaternion norm (or -1)."""
    for x in p:
        if not math.isfinite(x):
            return -1.0
    n = math.sqrt(p[3] * p[3] + p[4] * p[4] + p[5] * p[5] + p[6] * p[6])
    for i in range(3):
        out[i] = p[i]
    for i in range(3, 7):
        out[i] = p[i] / n
    return n


@numba.njit(cache=True)
def pose_from_homogeneous(H, out):  # pragma: no cover - numba
    """4x4 homogeneous transform -> pose [x, y, z, qw, qx, qy, qz] in ``out`` (7)."""
    for i in range(3):
        out[i] = H[i, 3]
    mat2quat(H, out[3:7])


def check_vec(x, n: int, name: str) -> np.ndarray:
    """``x`` as a float array of shape (n,), or a ValueError naming ``name``."""
    a = np.asarray(x, dtype=float)
    if a.shape != (n,):
        raise ValueError(f"{name} must have shape ({n},), got {a.shape}")
    if not _finite(a):
        raise ValueError(f"{name} contains NaN or inf: {a}")
    return a


def check_pose(pose: Sequence[float] | np.ndarray, name: str = "pose") -> np.ndarray:
    """A validated copy of a pose with the quaternion normalised (|norm - 1| <= 1e-6 required)."""
    p = np.asarray(pose, dtype=float)
    if p.shape != (7,):
        raise ValueError(
            f"{name} must be a 7-vector [x, y, z, qw, qx, qy, qz], got shape {p.shape}"
        )
    out = np.empty(7)
    n = _normalized_pose(p, out)
    if n < 0:
        raise ValueError(f"{name} contains NaN or inf: {p}")
    if abs(n - 1.0) > 1e-6:
        raise ValueError(f"{name} quaternion (w, x, y, z) = {p[3:]} is not unit (norm {n:.9f})")
    return out


def se3_to_pose(M: pin.SE3) -> np.ndarray:
    """Pinocchio ``SE3`` -> lfd pose ``[x, y, z, qw, qx, qy, qz]`` (handles the xyzw boundary)."""
    q = pin.Quaternion(M.rotation)
    q.normalize()
    return np.concatenate([M.translation, quat_from_xyzw(q.coeffs())])


def pose_to_se3(pose: Sequence[float] | np.ndarray) -> pin.SE3:
    """lfd pose ``[x, y, z, qw, qx, qy, qz]`` -> Pinocchio ``SE3``."""
    p = check_pose(pose)
    x, y, z, w = quat_to_xyzw(p[3:])
    return pin.SE3(pin.Quaternion(w, x, y, z).toRotationMatrix(), p[:3].copy())


# --------------------------------------------------------------------------------------------
# Locating the URDF
# --------------------------------------------------------------------------------------------


@lru_cache(maxsize=1)
def panda_urdf_path() -> pathlib.Path:
    """Absolute path of ``panda.urdf`` inside the installed ``example-robot-data`` distribution.

    The distribution has no Python module (it is a cmeel package), so the file is found through
    ``importlib.metadata`` in the distribution's RECORD, not through a hard-coded prefix.
    """
    try:
        dist = importlib.metadata.distribution("example-robot-data")
    except importlib.metadata.PackageNotFoundError as e:  # pragma: no cover - env problem
        raise FileNotFoundError(
            "the PyPI package 'example-robot-data' is not installed; it provides the Panda URDF"
        ) from e
    suffix = "robots/panda_description/urdf/panda.urdf"
    for f in dist.files or ():
        if str(f).replace("\\", "/").endswith(suffix):
            path = pathlib.Path(dist.locate_file(f)).resolve()
            if path.is_file():
                return path
    raise FileNotFoundError(f"{suffix} not found in the files of example-robot-data {dist.version}")


def _resolve_mesh(file: str, urdf: pathlib.Path) -> pathlib.Path:
    """Absolute path of a URDF mesh reference ``package://example-robot-data/robots/...``."""
    # urdf = <share>/example-robot-data/robots/panda_description/urdf/panda.urdf
    package_root = urdf.parents[3]  # <share>/example-robot-data
    if file.startswith("package://"):
        rel = file[len("package://") :]
        pkg, _, rest = rel.partition("/")
        if pkg != package_root.name:
            raise FileNotFoundError(f"mesh {file!r} refers to unknown package {pkg!r}")
        path = package_root / rest
    else:
        path = (urdf.parent / file) if not pathlib.Path(file).is_absolute() else pathlib.Path(file)
    path = path.resolve()
    if not path.is_file():
        raise FileNotFoundError(f"mesh {file!r} resolved to {path}, which does not exist")
    return path


# --------------------------------------------------------------------------------------------
# MuJoCo robot
# --------------------------------------------------------------------------------------------


def _set_frame(obj, pose: np.ndarray | None) -> None:
    if pose is None:
        return
    p = check_pose(pose, "base_pose")
    obj.pos = p[:3]
    obj.quat = p[3:]


def panda_spec(base_pose: Sequence[float] | np.ndarray | None = None) -> mujoco.MjSpec:
    """The Panda with hand, motors, F/T sensor and TCP as a ``mujoco.MjSpec`` (robot alone).

    Parameters
    ----------
    base_pose:
        Pose ``[x, y, z, qw, qx, qy, qz]`` of ``panda_link0`` in the parent frame (world, or the
        attachment frame when attached). ``None`` = identity.

    The returned spec has no physics options set (see :func:`lfd.sim.world.configure_physics`);
    attach it to a scene with :func:`attach_panda`. Element names: the URDF's body and joint
    names, actuators ``panda_joint{i}`` (torque motors, same name as the joint),
    :data:`GRIPPER_ACTUATOR`, sites :data:`TCP_SITE` and :data:`FT_SITE`, sensors
    :data:`FT_FORCE_SENSOR` and :data:`FT_TORQUE_SENSOR`.
    """
    urdf = panda_urdf_path()
    spec = mujoco.MjSpec.from_file(str(urdf))
    spec.modelname = "panda"
    for mesh in spec.meshes:
        mesh.file = str(_resolve_mesh(mesh.file, urdf))
    spec.compiler.fusestatic = False

    _set_frame(spec.body(ROOT_BODY), None if base_pose is None else np.asarray(base_pose))

    # Arm joints: armature and damping; torque motors with the Franka limits.
    for i, name in enumerate(ARM_JOINTS):
        j = spec.joint(name)
        j.armature = float(ARMATURE[i])
        j.damping = [float(JOINT_DAMPING[i]), 0.0, 0.0]
        j.frictionloss = 0.0
        j.actfrclimited = mujoco.mjtLimited.mjLIMITED_TRUE
        j.actfrcrange = [-TORQUE_LIMITS[i], TORQUE_LIMITS[i]]
        a = spec.add_actuator()
        a.name = name
        a.target = name
        a.trntype = mujoco.mjtTrn.mjTRN_JOINT
        a.set_to_motor()
        a.gear = [1.0, 0, 0, 0, 0, 0]
        a.ctrllimited = mujoco.mjtLimited.mjLIMITED_TRUE
        a.ctrlrange = [-TORQUE_LIMITS[i], TORQUE_LIMITS[i]]
        a.forcelimited = mujoco.mjtLimited.mjLIMITED_TRUE
        a.forcerange = [-TORQUE_LIMITS[i], TORQUE_LIMITS[i]]

    # Fingers: coupled (URDF mimic -> MuJoCo joint equality), driven through a width tendon.
    for name in FINGER_JOINTS:
        j = spec.joint(name)
        j.armature = FINGER_ARMATURE
        j.damping = [FINGER_DAMPING, 0.0, 0.0]
        j.actfrclimited = mujoco.mjtLimited.mjLIMITED_TRUE
        j.actfrcrange = [-2 * GRASP_FORCE_MAX, 2 * GRASP_FORCE_MAX]
    couplings = [e for e in spec.equalities if e.type == mujoco.mjtEq.mjEQ_JOINT]
    if len(couplings) != 1 or {couplings[0].name1, couplings[0].name2} != set(FINGER_JOINTS):
        raise RuntimeError("expected the URDF's finger mimic joint as one MuJoCo joint equality")
    couplings[0].name = "panda_finger_coupling"
    tendon = spec.add_tendon()
    tendon.name = GRIPPER_TENDON
    for name in FINGER_JOINTS:
        tendon.wrap_joint(name, 1.0)
    g = spec.add_actuator()
    g.name = GRIPPER_ACTUATOR
    g.target = GRIPPER_TENDON
    g.trntype = mujoco.mjtTrn.mjTRN_TENDON
    g.set_to_position(kp=GRIPPER_KP, kv=GRIPPER_KV)
    g.ctrllimited = mujoco.mjtLimited.mjLIMITED_TRUE
    g.ctrlrange = [0.0, GRIPPER_MAX_WIDTH]
    g.forcelimited = mujoco.mjtLimited.mjLIMITED_TRUE
    g.forcerange = [-GRASP_FORCE_MAX, GRASP_FORCE_MAX]

    # Geoms: names, colours, no self-collision, high-friction fingertip pads.
    for body in spec.bodies:
        for k, geom in enumerate(body.geoms):
            geom.contype = ROBOT_CONTYPE
            geom.conaffinity = ROBOT_CONAFFINITY
            geom.rgba = ROBOT_DARK_RGBA if body.name in ("panda_link7", HAND_BODY) else ROBOT_RGBA
            geom.friction = list(ROBOT_FRICTION)
            if body.name in ("panda_leftfinger", "panda_rightfinger"):
                side = "left" if "left" in body.name else "right"
                # The URDF's 4th finger box is the rubber tip with which to grasp.
                if k == 3:
                    geom.name = f"panda_{side}finger_pad"
                    geom.friction = list(PAD_FRICTION)
                    geom.condim = 4
                    geom.solref = list(PAD_SOLREF)
                    geom.solimp = list(PAD_SOLIMP)
                    geom.rgba = PAD_RGBA
                else:
                    geom.name = f"panda_{side}finger_collision{k}"
            else:
                geom.name = f"{body.name}_collision" + ("" if k == 0 else str(k))
    for side in ("left", "right"):
        pad = spec.geom(f"panda_{side}finger_pad")
        if pad is None or pad.type != mujoco.mjtGeom.mjGEOM_BOX:
            raise RuntimeError(f"fingertip pad box of the {side} finger not found in the URDF")

    # Sites and the wrist force/torque sensor.
    hand = spec.body(HAND_BODY)
    ft = hand.add_site()
    ft.name = FT_SITE
    ft.size = [0.01, 0.01, 0.01]
    ft.rgba = [0.9, 0.3, 0.1, 0.0]
    ft.group = 4
    tcp = spec.body(TCP_BODY).add_site()
    tcp.name = TCP_SITE
    tcp.size = [0.005, 0.005, 0.005]
    tcp.rgba = [0.1, 0.8, 0.2, 0.0]
    tcp.group = 4
    for sname, stype in (
        (FT_FORCE_SENSOR, mujoco.mjtSensor.mjSENS_FORCE),
        (FT_TORQUE_SENSOR, mujoco.mjtSensor.mjSENS_TORQUE),
    ):
        s = spec.add_sensor()
        s.name = sname
        s.type = stype
        s.objtype = mujoco.mjtObj.mjOBJ_SITE
        s.objname = FT_SITE
    return spec


def panda_mjcf(base_pose: Sequence[float] | np.ndarray | None = None) -> str:
    """The robot of :func:`panda_spec` as an MJCF string (absolute mesh paths).

    MuJoCo's XML writer rounds numbers to 6 significant digits, so a model compiled from this
    string differs from the URDF (and from :class:`PinocchioPanda`) at the ~1e-6 relative level.
    Prefer attaching the spec (:func:`attach_panda`), which keeps the URDF values exactly.
    """
    return panda_spec(base_pose).to_xml()


def attach_panda(
    scene: mujoco.MjSpec,
    base_pose: Sequence[float] | np.ndarray | None = None,
    prefix: str = "",
    parent: mujoco.MjsBody | None = None,
) -> mujoco.MjsFrame:
    """Attach the Panda of :func:`panda_spec` to ``scene`` (in place) and return the frame.

    Parameters
    ----------
    scene:
        The workcell / task scene spec (table, parts, ...).
    base_pose:
        Pose of ``panda_link0`` in ``parent`` (world by default); ``None`` = identity.
    prefix:
        Prefix of every robot element name (use one per robot if a scene holds several);
        :class:`lfd.sim.world.World` takes the same prefix. MuJoCo warns that an empty prefix
        "may prevent the model from being saved correctly"; compiling and ``to_xml`` work
        (tested), but :func:`lfd.sim.world.workcell_spec` avoids the attachment altogether.
    parent:
        A body of ``scene`` welded to the world (default: the worldbody).
    """
    body = scene.worldbody if parent is None else parent
    frame = body.add_frame()
    _set_frame(frame, None if base_pose is None else np.asarray(base_pose))
    robot = panda_spec()
    if prefix:
        scene.attach(robot, prefix=prefix, frame=frame)
        return frame
    # MuJoCo's C library warns about the empty prefix on stdout and into ./MUJOCO_LOG.TXT; route
    # exactly that message away for the duration of the call (others become Python warnings).
    previous = mujoco.get_mju_user_warning()

    def _handler(msg: str) -> None:
        if not msg.startswith(EMPTY_PREFIX_WARNING):
            warnings.warn(f"MuJoCo: {msg}", RuntimeWarning, stacklevel=3)

    mujoco.set_mju_user_warning(_handler)
    try:
        scene.attach(robot, prefix=prefix, frame=frame)
    finally:
        mujoco.set_mju_user_warning(previous)
    return frame


EMPTY_PREFIX_WARNING = "Attaching a spec with an empty prefix"
"""Start of MuJoCo's warning about ``attach`` with an empty prefix (harmless here: the robot's
names do not clash with the scene's; ``compile`` and ``to_xml`` work)."""


# --------------------------------------------------------------------------------------------
# Pinocchio model (the controller's model of the robot)
# --------------------------------------------------------------------------------------------


class PinocchioPanda:
    """The controller's rigid-body model of the arm: Pinocchio, from the same URDF as MuJoCo.

    The two finger joints are locked at ``finger_opening`` (each finger's travel, m), so the
    model has the 7 arm joints (``nq = nv = 7``). ``model.armature`` is :data:`ARMATURE`, so that
    :meth:`mass_matrix` is the arm block of MuJoCo's ``mj_fullM``. Frames :data:`TCP_SITE` and
    :data:`FT_SITE` sit at exactly the placements of the MuJoCo sites of the same names.

    Parameters
    ----------
    base_pose:
        Pose of ``panda_link0`` in the world ``[x, y, z, qw, qx, qy, qz]`` (``None`` = identity);
        must be the same as in the MuJoCo scene (:class:`lfd.sim.world.World` reads it from the
        compiled model).
    gravity:
        World gravity vector (default ``(0, 0, -9.81)``, MuJoCo's default).
    finger_opening:
        Lock position of each finger joint [m].
    armature:
        Reflected rotor inertias (default :data:`ARMATURE`); changing it is a model mismatch.

    The methods take ``q`` (7,) and return fresh arrays; they are for analysis and tests. The
    1 kHz controller (:mod:`lfd.sim.impedance`) uses :attr:`model` and its own ``Data``.
    """

    def __init__(
        self,
        base_pose: Sequence[float] | np.ndarray | None = None,
        gravity: Sequence[float] | np.ndarray = (0.0, 0.0, -9.81),
        finger_opening: float = FINGER_LOCK,
        armature: Sequence[float] | np.ndarray | None = None,
    ) -> None:
        if not 0.0 <= finger_opening <= GRIPPER_MAX_WIDTH / 2:
            raise ValueError(f"finger_opening must be in [0, 0.04] m, got {finger_opening}")
        full = pin.buildModelFromUrdf(str(panda_urdf_path()))
        lock = [full.getJointId(n) for n in FINGER_JOINTS]
        if any(j >= full.njoints for j in lock):
            raise RuntimeError("finger joints not found in the Pinocchio model of the URDF")
        q_ref = pin.neutral(full)
        for j in lock:
            q_ref[full.joints[j].idx_q] = finger_opening
        model = pin.buildReducedModel(full, lock, q_ref)
        if model.nq != 7 or model.nv != 7 or tuple(model.names[1:]) != ARM_JOINTS:
            raise RuntimeError(f"unexpected reduced model joints {list(model.names)}")

        # Base placement: every joint and frame attached to the universe is moved by base_pose.
        self.base = pin.SE3.Identity() if base_pose is None else pose_to_se3(base_pose)
        for j in range(1, model.njoints):
            if model.parents[j] == 0:
                model.jointPlacements[j] = self.base * model.jointPlacements[j]
        for f in model.frames:
            if f.parentJoint == 0 and f.name != "universe":
                f.placement = self.base * f.placement

        arm = ARMATURE if armature is None else np.asarray(armature, dtype=float)
        if arm.shape != (7,) or not np.all(np.isfinite(arm)) or np.any(arm < 0):
            raise ValueError(f"armature must be 7 non-negative numbers, got {arm}")
        model.armature = arm.copy()
        g = np.asarray(gravity, dtype=float)
        if g.shape != (3,) or not np.all(np.isfinite(g)):
            raise ValueError(f"gravity must be a finite 3-vector, got {g}")
        model.gravity = pin.Motion(g, np.zeros(3))

        # Frames at exactly the MuJoCo site placements.
        hand = model.frames[model.getFrameId(HAND_BODY)]
        tcp = model.frames[model.getFrameId(TCP_BODY)]
        self.ft_frame = model.addFrame(
            pin.Frame(
                FT_SITE,
                hand.parentJoint,
                model.getFrameId(HAND_BODY),
                hand.placement,
                pin.FrameType.OP_FRAME,
            )
        )
        self.tcp_frame = model.addFrame(
            pin.Frame(
                TCP_SITE,
                tcp.parentJoint,
                model.getFrameId(TCP_BODY),
                tcp.placement,
                pin.FrameType.OP_FRAME,
            )
        )
        self.model: pin.Model = model
        self.data: pin.Data = model.createData()
        self.finger_opening = float(finger_opening)
        self.q_lower = model.lowerPositionLimit.copy()
        self.q_upper = model.upperPositionLimit.copy()

    def add_payload(self, mass: float, com, inertia=None) -> None:
        """Add a rigid load held at the TCP to the model (as a Franka's ``setLoad``): ``mass``
        [kg] with its centre ``com`` (3, m, in the TCP frame) and ``inertia`` (3x3 about the
        centre, TCP axes; default 0). Changes ``M``, ``Lambda`` and ``g`` of every user of the
        model (the controller included); kinematics are unchanged."""
        c = check_vec(com, 3, "com")
        Ic = np.zeros((3, 3)) if inertia is None else np.asarray(inertia, dtype=float)
        if not (math.isfinite(mass) and mass >= 0) or Ic.shape != (3, 3):
            raise ValueError(f"payload needs mass >= 0 and a 3x3 inertia, got {mass}, {Ic.shape}")
        tcp = self.model.frames[self.tcp_frame]
        load = pin.Inertia(float(mass), c, 0.5 * (Ic + Ic.T))
        j = tcp.parentJoint
        self.model.inertias[j] = self.model.inertias[j] + tcp.placement.act(load)

    def _q(self, q) -> np.ndarray:
        q = np.asarray(q, dtype=float)
        if q.shape != (7,) or not np.all(np.isfinite(q)):
            raise ValueError(f"q must be a finite 7-vector, got {q!r}")
        return q

    def frame_pose(self, q, frame: str = TCP_SITE) -> np.ndarray:
        """Pose ``[x, y, z, qw, qx, qy, qz]`` of ``frame`` in the world at ``q``."""
        fid = self._frame_id(frame)
        pin.framesForwardKinematics(self.model, self.data, self._q(q))
        return se3_to_pose(self.data.oMf[fid])

    def jacobian(self, q, frame: str = TCP_SITE) -> np.ndarray:
        """6x7 Jacobian (linear; angular) of ``frame``, world-aligned (= MuJoCo ``mj_jacSite``)."""
        fid = self._frame_id(frame)
        return pin.computeFrameJacobian(
            self.model, self.data, self._q(q), fid, pin.LOCAL_WORLD_ALIGNED
        ).copy()

    def mass_matrix(self, q) -> np.ndarray:
        """7x7 joint-space inertia matrix including armature (CRBA, symmetrised)."""
        M = pin.crba(self.model, self.data, self._q(q))
        return np.triu(M) + np.triu(M, 1).T

    def bias(self, q, qd) -> np.ndarray:
        """Coriolis, centrifugal and gravity torques ``C(q, qd) qd + g(q)`` (7,)."""
        qd = np.asarray(qd, dtype=float)
        if qd.shape != (7,) or not np.all(np.isfinite(qd)):
            raise ValueError(f"qd must be a finite 7-vector, got {qd!r}")
        return pin.nonLinearEffects(self.model, self.data, self._q(q), qd).copy()

    def gravity(self, q) -> np.ndarray:
        """Gravity torques ``g(q)`` (7,)."""
        return pin.computeGeneralizedGravity(self.model, self.data, self._q(q)).copy()

    def _frame_id(self, frame: str) -> int:
        if frame == TCP_SITE:
            return self.tcp_frame
        if frame == FT_SITE:
            return self.ft_frame
        if not self.model.existFrame(frame):
            raise ValueError(f"unknown frame {frame!r}")
        return self.model.getFrameId(frame)


# --------------------------------------------------------------------------------------------
# Joint friction (plant levels; the controller's friction compensation)
# --------------------------------------------------------------------------------------------


@numba.njit(cache=True)
def _sigmoid_friction(qd, phi, offset, out):  # pragma: no cover - numba
    """``out[i] = phi1_i / (1 + exp(-phi2_i (qd_i + phi3_i))) - offset_i`` (7 joints)."""
    for i in range(7):
        out[i] = phi[0, i] / (1.0 + math.exp(-phi[1, i] * (qd[i] + phi[2, i]))) - offset[i]


class JointFriction:
    """Sigmoid joint friction of Gaz et al. (RA-L 2019), per joint ``i``:

        tau_f,i(qdot_i) = phi1_i / (1 + exp(-phi2_i (qdot_i + phi3_i)))
                          - phi1_i / (1 + exp(-phi2_i phi3_i))

    the torque the motor spends on friction (zero at rest by construction: the constant is the
    published model's own offset). The friction torque ON the joint is ``-tau_f``. Its limits
    are the Coulomb levels ``coulomb() = (phi1 (1 - s), phi1 s)``, ``s = 1 / (1 + exp(-phi2
    phi3))`` (for qdot -> +inf and the magnitude for qdot -> -inf); its slope at rest, about
    ``phi1 phi2 / 4`` (0.7-2 Nm s/rad), is a viscous friction at the slow speeds of the skills.

    Parameters
    ----------
    phi:
        (3, 7) ``phi1, phi2, phi3`` per joint (default :data:`JOINT_FRICTION`).
    scale:
        Scalar or 7 factors of the amplitudes ``phi1`` (``2``: twice the friction; a model's
        amplitude error).
    """

    def __init__(self, phi=None, scale=1.0) -> None:
        phi = JOINT_FRICTION if phi is None else np.asarray(phi, dtype=float)
        if phi.shape != (3, 7) or not np.all(np.isfinite(phi)):
            raise ValueError(f"phi must be a finite (3, 7) array, got shape {phi.shape}")
        k = np.broadcast_to(np.asarray(scale, dtype=float), (7,))
        if not np.all(np.isfinite(k)) or np.any(k < 0):
            raise ValueError(f"friction scale must be >= 0, got {scale}")
        self.phi = phi.copy()
        self.phi[0] = self.phi[0] * k
        self.phi.setflags(write=False)
        self._s = 1.0 / (1.0 + np.exp(-self.phi[1] * self.phi[2]))
        self._offset = self.phi[0] * self._s
        self._out = np.zeros(7)

    def __call__(self, qd, out=None) -> np.ndarray:
        """``tau_f(qd)`` (7,): into ``out`` (no allocation) or a buffer of this object (valid
        until the next call)."""
        o = self._out if out is None else out
        _sigmoid_friction(np.asarray(qd, dtype=float), self.phi, self._offset, o)
        return o

    def coulomb(self) -> np.ndarray:
        """(2, 7): the friction's magnitude for qdot -> +inf (row 0) and qdot -> -inf (row 1)."""
        return np.stack([self.phi[0] * (1.0 - self._s), self._offset])


@dataclass
class PandaModel:
    """The robot alone: its ``MjSpec``, the compiled ``MjModel``, and the Pinocchio model.

    ``PandaModel()`` compiles :func:`panda_spec` (no scene, default physics options: use
    :class:`lfd.sim.world.World` to simulate). Useful to inspect the robot and to test that the
    two engines agree (``tests/test_sim_robot.py``).
    """

    spec: mujoco.MjSpec
    model: mujoco.MjModel
    kinematics: PinocchioPanda

    @classmethod
    def build(
        cls,
        base_pose: Sequence[float] | np.ndarray | None = None,
        finger_opening: float = FINGER_LOCK,
    ) -> PandaModel:
        spec = panda_spec(base_pose)
        model = spec.compile()
        kin = PinocchioPanda(
            base_pose, gravity=model.opt.gravity.copy(), finger_opening=finger_opening
        )
        return cls(spec=spec, model=model, kinematics=kin)

    def joint_qpos_ids(self) -> np.ndarray:
        """qpos addresses of the 7 arm joints."""
        return np.array([self.model.jnt_qposadr[self.model.joint(n).id] for n in ARM_JOINTS])

    def joint_dof_ids(self) -> np.ndarray:
        """dof addresses of the 7 arm joints."""
        return np.array([self.model.jnt_dofadr[self.model.joint(n).id] for n in ARM_JOINTS])
