"""A simulated kinesthetic teacher: a human hand that guides the gravity-compensated Panda.

The paper's demonstrations are kinesthetic (Sec. IV, eq. 4): a person grabs the robot, which is
in gravity compensation, and moves it through the skill while a wrist-mounted F/T sensor records
the contact forces. Our demonstrations must come from such a teacher, **not** from the skill
model under test (the book's Implementation notes, "The simulated teacher"). This module knows
nothing of learning: it imports no ``lfd.tphsmm`` / ``lfd.attractor`` / ``lfd.stiffness`` (a
test checks the import graph).

The mechanism
-------------
The robot runs in teaching mode (:meth:`lfd.sim.world.World.set_teaching`: ``tau = g(q) - d qdot``,
gravity compensation plus a little joint friction ``joint_damping``). The teacher's hand is an
impedance acting on the robot's handle **above** the wrist sensor
(``World.apply_tcp_wrench(..., below_sensor=False)``), so the sensor measures only the tool side,
i.e. the environment's wrench on the tool, as in real kinesthetic teaching. At every physics
step (1 kHz) the hand applies

.. math::

    F_h = K_h(s)\\,(x_h \\ominus x) + D_h(s)\\,(\\dot x_h - \\dot x) + c_{ff} \\hat M \\ddot x_h
          + F_{tremor}(t)

- ``x_h(t)``: the hand's set-point, a task-aware path through stage waypoints placed relative
  to the TRUE part poses of the trial (the teacher sees the parts), but only what a person
  sees: slide_peg's teeth angle (hidden by the peg) is not used; the teacher pushes the peg
  lightly onto the chamfered teeth with the handle loose about the tool axis
  (:data:`TWIST_HAND_ROT_STIFFNESS`), waits while the chamfers turn it into a gap, and the
  recorded pose shows the twist they produced: minimum-jerk segments
  (``10 s^3 - 15 s^4 + 6 s^5``, orientation along the geodesic), an optional lateral *bow* of
  free-space motions, an optional *wiggle* circle (insertion), and an *aim error* (the teacher's
  visual estimate of where the parts are is off by a fraction of a millimetre).
  ``x_h ⊖ x`` is the position difference and the world-frame rotation vector of
  ``q_h q^{-1}`` (:func:`lfd.manifolds.quat_log`), so ``K_h`` is in N/m and Nm/rad.
- ``K_h(s)``: the hand's stiffness in stage ``s`` (table :data:`HAND_STIFFNESS`): diagonal in the
  skill's task frame (the fixture or part frame, z up), rotated to the world,
  ``K = R diag(k) R^T``. Compliant in free space, stiff while pushing, compliant in rotation
  while twisting (slide_peg: next to nothing about the tool axis). At a stage change it ramps
  linearly to the new value within ``stiffness_ramp`` (co-contraction takes ~0.1 s).
- ``D_h(s)``: damping ``2 zeta sqrt(k_i m_i)`` per task axis, ``zeta = damping_ratio`` relative to
  the robot's apparent inertia ``m_i`` along that axis.
- ``c_ff \\hat M \\ddot x_h``: the anticipatory (feed-forward) force of the teacher's internal
  model of the robot's inertia. ``\\hat M`` = diagonal of the task-space inertia
  ``Lambda = (J M^-1 J^T)^-1`` at the start configuration (world axes; humans learn how heavy a
  tool feels along each direction), scaled by ``c_ff = feedforward`` (< 1: the internal model is
  imperfect, the stiffness corrects the rest). Without it a 6-12 kg apparent mass on a
  300 N/m hand lags centimetres behind in a 1 s skill.
- forces on the parts come from pushing the hand's set-point *beyond* the contact:
  ``x_h = x_contact - F_target / k_h`` along the push direction (:data:`PUSH_FORCE`).
- ``F_tremor``: physiological tremor, narrow-band noise (white noise through a 2nd-order
  Butterworth band-pass ``[f0 - tremor_halfwidth, f0 + tremor_halfwidth]``, ``f0 ~ U(tremor_f0)``
  Hz) of RMS ``~U(tremor_force_rms)`` N per axis and ``~U(tremor_torque_rms)`` Nm per axis.
  Through the robot's apparent mass of several kilograms this moves the TCP by tens of
  micrometres per axis in the tremor band (the Demonstrations page measures it on the dataset):
  a clear peak of the velocity spectrum, and a small ripple on the measured contact force.

Timing: each stage's nominal duration is multiplied by ``U(1 +- stage_time_jitter)`` and the
whole demonstration is rescaled to ``T_m = T U(1 +- duration_jitter)`` where ``T`` is the skill's
duration of paper Table I. Demonstrations therefore have ``T_m * 100`` steps, not exactly ``T``
(paper eq. 4 indexes them ``t = 1..T_m``; the TP-HSMM's duration model absorbs the spread).

Recording (paper Sec. VI-B: logged at 100 Hz; physics at 1 kHz)
---------------------------------------------------------------
Samples ``t_k = k / 100`` s, ``k = 0 .. N-1``, from the start of the demonstration:

- ``pose``, ``twist``: the robot's report (:meth:`World.observe`, the controller's Pinocchio model
  at the measured joint state: forward kinematics and ``J qdot``) at ``t_k`` exactly;
- ``accel``: ``(v(t_k + 5 ms) - v(t_k - 5 ms)) / 10 ms`` from the 1 kHz twists, i.e. the mean of
  the true TCP acceleration over the 10 ms sample interval centred on ``t_k`` (one-sided at the
  first sample); the time derivative of the world-frame twist;
- ``wrench``: the wrist sensor (world frame, tool gravity removed, environment-on-tool,
  100 Hz first-order filter and sensor noise of the trial), averaged over the 11 physics samples
  ``t_k +- 5 ms`` (a boxcar anti-alias filter before the 100 Hz decimation);
- ``parts``: the task frames of :meth:`Task.frames` (``"robot"``, ``"object"``, ``"global"``)
  and every part of :meth:`Task.part_poses` at ``t_k``;
- ``gripper``: the measured finger opening [m];
- ``stage``: the index of the teacher's stage at ``t_k`` into ``meta["stage_names"]``;
- ``extras``: ``hand_pose`` (T, 7) the hand's set-point ``x_h``, ``hand_wrench`` (T, 6) the hand's
  wrench on the robot (same boxcar as the sensor; it is NOT measured by the sensor),
  ``hand_stiffness`` (T, 6, 6) the hand's ``K_h(t)`` in the world frame (block diagonal).

``meta["teacher"]`` holds the per-stage truth (name, time span, translational and rotational
3x3 stiffness and damping in the world frame), the tremor's draws, the apparent inertia, the
aim error and the timing draws; ``meta["task"]`` the trial's random draws; ``meta["check"]`` the
physical success check after ``task.settle`` seconds of holding the final set-point.

Everything random is drawn from ``numpy.random.default_rng(seed)`` of the teacher (the scene's
own randomisation comes from the task's seed): a demonstration is reproducible bit for bit on
the same machine.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import asdict, dataclass, field

import numpy as np
from scipy import signal

from lfd.demo import Demo
from lfd.manifolds import min_jerk, quat_conj, quat_exp, quat_log, quat_mul, quat_to_matrix
from lfd.sim.tasks import params as P
from lfd.sim.tasks.common import Task, tcp_down
from lfd.sim.tasks.insert_shaft import GEAR_Z0
from lfd.sim.tasks.mount_gear import TUNNEL_END_Y
from lfd.sim.tasks.slide_peg import RIB_TOP, SHAFT_TOP, WASHER_TOP

__all__ = [
    "HAND_STIFFNESS",
    "PUSH_FORCE",
    "RECORD_HZ",
    "STAGE_NAMES",
    "HandSegment",
    "StageImpedance",
    "TeacherParams",
    "demonstrate",
    "hand_script",
    "stage_stiffness",
]

RECORD_HZ = 100.0
"""Logging rate of the demonstrations [Hz] (paper Sec. VI-B)."""


# ------------------------------------------------------------------------------------------
# The teacher's hand: stiffness per stage and skill
# ------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class StageImpedance:
    """The hand's stiffness in one stage, diagonal in the skill's task frame (z up).

    ``k_trans``: (x, y, z) [N/m]; ``k_rot``: about (x, y, z) [Nm/rad].
    """

    k_trans: tuple[float, float, float]
    k_rot: tuple[float, float, float]

    def diag(self) -> np.ndarray:
        return np.array([*self.k_trans, *self.k_rot], dtype=float)


def _S(kt, kr) -> StageImpedance:
    kt = (kt,) * 3 if np.isscalar(kt) else tuple(kt)
    kr = (kr,) * 3 if np.isscalar(kr) else tuple(kr)
    return StageImpedance(tuple(float(v) for v in kt), tuple(float(v) for v in kr))


#: Stage names of each skill, in order (``demo.stage`` indexes this list).
STAGE_NAMES: dict[str, tuple[str, ...]] = {
    "grasp_gear": ("approach", "grasp", "lift"),
    "pick_shaft": ("approach", "grasp", "lift"),
    "pick_peg": ("approach", "grasp", "lift"),
    "mount_gear": ("approach", "slide", "push"),
    "insert_shaft": ("approach", "wiggle", "push"),
    "slide_peg": ("approach", "attach", "slide", "twist", "push"),
    "press_pcb": ("approach", "press", "release", "transition", "press", "retreat"),
}

#: The teacher's rotational stiffness about the tool axis while twisting and pushing slide_peg's
#: peg [Nm/rad]: the teacher lets the handle turn in a loose grip (next to nothing; a relaxed
#: wrist, 2-5 Nm/rad, would hold the keys on the chamfers). The chamfers' torque under the
#: 10 N push is only ~0.02 Nm at the keys' 9.5 mm radius (45 deg flanks with friction up to
#: 0.65 pass ~0.2 F tangentially), and it must turn the peg up to ~35 deg (0.6 rad).
TWIST_HAND_ROT_STIFFNESS = 0.02

#: The hand's stiffness per skill and stage, in the task frame (fixture/part, z up).
#: Translational N/m, rotational Nm/rad. Human arm endpoint stiffness is ~200-500 N/m relaxed
#: and rises to ~1-3 kN/m with co-contraction (Mussa-Ivaldi 1985, Burdet 2001); the wrist is
#: ~2-5 Nm/rad relaxed and ~10-20 Nm/rad when holding a tool firmly.
HAND_STIFFNESS: dict[str, dict[str, StageImpedance]] = {
    # picks: relaxed transport, firmer for the precise descent and grasp, then lift
    "grasp_gear": {"approach": _S(400, 5), "grasp": _S(700, 8), "lift": _S(500, 6)},
    "pick_shaft": {"approach": _S(400, 5), "grasp": _S(700, 8), "lift": _S(500, 6)},
    "pick_peg": {"approach": _S(400, 5), "grasp": _S(700, 8), "lift": _S(500, 6)},
    # mount_gear: the key follows the tunnel (fixture y): compliant across it (x) and in yaw so
    # that the walls steer the gear; a light but firmer push down at the end
    "mount_gear": {
        "approach": _S(300, 5),
        "slide": _S((250, 600, 400), (8, 8, 2)),
        "push": _S((250, 600, 1500), (8, 8, 3)),
    },
    # insert_shaft: compliant wiggling into the 1 mm clearance, holding the shaft upright; a
    # large, stiff push to click
    "insert_shaft": {
        "approach": _S(300, 8),
        "wiggle": _S((300, 300, 600), 10),
        "push": _S((600, 600, 2500), 15),
    },
    # slide_peg: precise attach, slide down, then a light push with the handle held loosely
    # about the tool axis (z), see TWIST_HAND_ROT_STIFFNESS; upright about x, y as before
    "slide_peg": {
        "approach": _S(300, 5),
        "attach": _S((800, 800, 500), 8),
        "slide": _S((500, 500, 500), 8),
        "twist": _S((500, 500, 1500), (8, 8, TWIST_HAND_ROT_STIFFNESS)),
        "push": _S((500, 500, 1500), (8, 8, TWIST_HAND_ROT_STIFFNESS)),
    },
    # press_pcb: stiff presses, an accurate transition (< 2 mm), relaxed approach and retreat
    "press_pcb": {
        "approach": _S(300, 5),
        "press": _S((1000, 1000, 2500), 12),
        "release": _S(600, 8),
        "transition": _S((800, 800, 600), 8),
        "retreat": _S(300, 5),
    },
}

#: Force the teacher means to exert in each pushing stage [N] (set-point beyond the contact).
#: Thresholds of the scene (lfd.sim.tasks.params): click 35 N +-10 %, PCB pins 9 N each +-10 %
#: (site 1 presses two pins, > 19.8 N) and damage above 65 N, gear latch 6 N, peg washer 5 N.
PUSH_FORCE: dict[str, float] = {
    "insert_shaft": 55.0,
    "press_pcb": 32.0,
    "mount_gear": 12.0,
    "slide_peg": 10.0,
}

#: Force along mount_gear's tunnel with which the teacher keeps the key against the tunnel's end
#: wall [N]: a person slides the gear until it stops, and keeps it there while pushing it down.
#: The end is felt, not seen: the teacher's slide set-point lies beyond the wall by this force
#: over the hand's stiffness along the tunnel. Without it the key stops where the teacher's eye
#: put it, half a millimetre short of the wall, and a skill whose perceived frame is off by as
#: much leaves the key's back end on the tunnel floor's edge, so the push cannot reach the latch.
SLIDE_END_FORCE = 1.5


def stage_stiffness(skill: str, stage: str, R: np.ndarray | None = None) -> tuple[np.ndarray,
                                                                                 np.ndarray]:
    """World-frame (translational, rotational) 3x3 hand stiffness of ``stage`` of ``skill``,
    ``R diag(k) R^T`` with ``R`` the task frame's rotation (identity by default)."""
    try:
        s = HAND_STIFFNESS[skill][stage]
    except KeyError:
        raise ValueError(f"no hand stiffness for skill {skill!r} stage {stage!r}") from None
    R = np.eye(3) if R is None else np.asarray(R, dtype=float)
    return R @ np.diag(s.k_trans) @ R.T, R @ np.diag(s.k_rot) @ R.T


# ------------------------------------------------------------------------------------------
# Parameters
# ------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class TeacherParams:
    """Parameters of the simulated teacher (ranges are per-demonstration uniform draws)."""

    damping_ratio: float = 0.7
    """Hand damping ratio w.r.t. the robot's apparent inertia along each task axis."""
    feedforward: float = 0.8
    """Fraction of the inertial force ``M_hat xdd_h`` the teacher anticipates."""
    joint_damping: float = 0.0
    """Viscous joint damping of the robot in teaching mode [Nm s/rad] (joint friction)."""
    stiffness_ramp: float = 0.1
    """Time over which the hand's stiffness changes at a stage boundary [s]."""
    stage_time_jitter: float = 0.15
    """Each stage's duration is scaled by U(1 +- this) before the total is rescaled."""
    duration_jitter: float = 0.05
    """Total duration T_m = T * U(1 +- this), T from paper Table I."""
    path_bow: float = 0.004
    """Largest lateral bow [m] of free-space motions (sin(pi s) profile, random direction)."""
    aim_error: float = 0.0003
    """Largest horizontal error [m] of the teacher's estimate of the part position (uniform
    in a disc), applied to every waypoint after the first approach."""
    wiggle_radius: tuple[float, float] = (0.0004, 0.0008)
    """Radius range [m] of the insertion wiggle (circle of the set-point)."""
    wiggle_freq: tuple[float, float] = (2.0, 3.0)
    """Frequency range [Hz] of the insertion wiggle."""
    tremor_f0: tuple[float, float] = (9.0, 11.0)
    """Centre frequency range of the tremor [Hz] (physiological tremor: 8-12 Hz)."""
    tremor_halfwidth: float = 1.0
    """Half width of the tremor's band-pass [Hz]."""
    tremor_force_rms: tuple[float, float] = (0.5, 1.0)
    """RMS range of the tremor force per axis [N]."""
    tremor_torque_rms: tuple[float, float] = (0.01, 0.03)
    """RMS range of the tremor torque per axis [Nm]."""
    record_hz: float = RECORD_HZ
    """Logging rate [Hz]; must divide the physics rate."""

    def to_dict(self) -> dict:
        d = asdict(self)
        return {k: list(v) if isinstance(v, tuple) else v for k, v in d.items()}


# ------------------------------------------------------------------------------------------
# The hand's path: stage waypoints relative to the true part poses
# ------------------------------------------------------------------------------------------
@dataclass
class HandSegment:
    """One piece of the hand's path: min-jerk to ``pose`` in ``T`` s (nominal) in ``stage``.

    ``gripper``: finger opening commanded at the segment's start (the teacher presses the
    gripper button), with ``grip_force``; ``free``: a free-space motion (may bow);
    ``wiggle``: set-point circles during the segment; ``aim``: the aim error applies.
    """

    stage: str
    T: float
    pose: np.ndarray
    gripper: float | None = None
    grip_force: float = 70.0
    free: bool = False
    wiggle: bool = False
    aim: bool = True


def _task_rotation(task: Task) -> np.ndarray:
    """Rotation of the skill's task frame (yaw of the fixture or of the part)."""
    if hasattr(task, "part_rest"):
        return quat_to_matrix(task.part_rest[3:])
    return quat_to_matrix(task.fixture_pose[3:])


#: The teacher grasps this much higher than the scene's nominal grasp pose [m]: the finger
#: pads then stay clear of what lies under the grasped section (the gear's disc under its hub).
PICK_GRASP_RAISE = 0.002


def _script_pick(task) -> list[HandSegment]:
    g = task.grasp_pose()
    g = np.concatenate([g[:3] + [0, 0, PICK_GRASP_RAISE], g[3:]])
    up = lambda dz: np.concatenate([g[:3] + [0, 0, dz], g[3:]])  # noqa: E731
    squeeze = max(task.part_width - 0.012, 0.0)  # Franka grasp(): ~60 N squeeze, below 70 N
    segs = [
        HandSegment("approach", 0.40, up(0.015), gripper=task.start_width, free=True, aim=False),
        HandSegment("grasp", 0.25, g),
        HandSegment("grasp", 0.25, g, gripper=squeeze),
        HandSegment("lift", 0.30, up(0.05)),
    ]
    if task.T > 1.5:
        segs.append(HandSegment("lift", task.T - 1.2, up(0.05)))
    return segs


def _script_mount_gear(task) -> list[HandSegment]:
    floor = P.CASING_TOP - P.TUNNEL_DEPTH
    F = PUSH_FORCE["mount_gear"]
    kz = HAND_STIFFNESS["mount_gear"]["push"].k_trans[2]
    g = lambda y, z: task.tcp_for_gear(task.gear_target(y, z))  # noqa: E731
    # the key's end meets the end wall at gear y = TUNNEL_END_Y - key half-length (0.5 mm)
    ky = HAND_STIFFNESS["mount_gear"]["slide"].k_trans[1]
    end = (TUNNEL_END_Y - 0.5 * P.GEAR_KEY_SIZE[1]) + SLIDE_END_FORCE / ky
    push = g(end, floor - P.MOUNT_LATCH_TRAVEL - F / kz)
    return [
        HandSegment("approach", 1.0, g(-P.MOUNT_SLIDE, P.CASING_TOP + 0.012), free=True,
                    aim=False),
        HandSegment("approach", 0.8, g(-P.MOUNT_SLIDE, floor + 0.0015)),
        HandSegment("slide", 1.5, g(end, floor + 0.001)),
        HandSegment("push", 0.8, push),
        HandSegment("push", 0.6, push),
    ]


def _script_insert_shaft(task) -> list[HandSegment]:
    yaw = task.fixture_yaw
    top = task.hole_top()
    gear_top = top + [0, 0, GEAR_Z0 - P.CASING_TOP + P.GEAR_HEIGHT]
    plunger = task.plunger_top_rest()
    F = PUSH_FORCE["insert_shaft"]
    kz = HAND_STIFFNESS["insert_shaft"]["push"].k_trans[2]
    push = task.tcp_for_tip(plunger - [0, 0, P.SHAFT_CLICK_TRAVEL + F / kz], yaw)
    return [
        HandSegment("approach", 1.1, task.tcp_for_tip(gear_top + [0, 0, 0.008], yaw),
                    free=True, aim=False),
        HandSegment("approach", 0.9, task.tcp_for_tip(top + [0, 0, 0.004], yaw)),
        HandSegment("wiggle", 1.6, task.tcp_for_tip(plunger + [0, 0, 0.004], yaw), wiggle=True),
        HandSegment("push", 1.3, push),
        HandSegment("push", 0.8, push),
    ]


def _script_slide_peg(task) -> list[HandSegment]:
    # The teacher does not know the teeth angle (hidden inside the peg): it keeps the peg's
    # orientation (``yaw0``, where the hand holds it now) and, in "twist" and "push", holds the
    # handle loosely about the tool axis (HAND_STIFFNESS) while pushing lightly: the chamfered
    # rib tops and key bottoms turn the peg into the nearest gap, and the recorded pose shows
    # the twist they produced.
    yaw0 = task.peg_local_yaw()
    F = PUSH_FORCE["slide_peg"]
    kz = HAND_STIFFNESS["slide_peg"]["push"].k_trans[2]
    pt = lambda z: task.tcp_for_peg(task.peg_target(z, yaw0))  # noqa: E731
    flank = RIB_TOP - 0.5 * (P.PEG_RIB_ROOF + P.PEG_KEY_ROOF)  # key tip on a rib's flank
    push = pt(WASHER_TOP - P.PEG_LATCH_TRAVEL - F / kz)
    # the twist takes its time: the chamfers' ~0.02 Nm turn the peg against the arm's own
    # joint damping (0.1 Nm s/rad at the wrist) at ~0.2 rad/s, i.e. up to ~3 s for 35 deg;
    # the teacher keeps the light push that long rather than pushing harder
    return [
        HandSegment("approach", 0.7, pt(SHAFT_TOP + 0.006), free=True, aim=False),
        HandSegment("attach", 0.5, pt(SHAFT_TOP - 0.006)),
        HandSegment("slide", 0.7, pt(RIB_TOP + 0.002)),
        HandSegment("twist", 0.3, pt(flank - F / kz)),  # a light push onto the chamfers
        HandSegment("twist", 1.9, pt(flank - F / kz)),  # ... held while the peg turns
        HandSegment("push", 0.5, pt(WASHER_TOP + 0.002)),  # down the ribs, slowing
        HandSegment("push", 0.4, push),
        HandSegment("push", 0.3, push),
    ]


def _script_press_pcb(task) -> list[HandSegment]:
    yaw = task.fixture_yaw
    F = PUSH_FORCE["press_pcb"]
    kz = HAND_STIFFNESS["press_pcb"]["press"].k_trans[2]
    tip = P.FINGER_TIP_BELOW_TCP
    segs = []
    for i in range(2):
        site = task.site_world(i)
        touch = site + [0, 0, tip + P.PCB_TRAVEL]  # TCP when the pads touch the unseated board
        press = tcp_down(site + [0, 0, tip - F / kz], yaw)  # beyond the seat by F / k
        if i == 0:
            segs.append(HandSegment("approach", 0.9, tcp_down(touch + [0, 0, 0.008], yaw),
                                    free=True, aim=False))
        else:
            segs.append(HandSegment("transition", 0.8, tcp_down(touch + [0, 0, 0.008], yaw)))
        segs += [
            HandSegment("press", 0.3, tcp_down(touch + [0, 0, 0.002], yaw)),
            HandSegment("press", 0.9, press),
            HandSegment("press", 0.3, press),
        ]
        if i == 0:
            segs.append(HandSegment("release", 0.4, tcp_down(touch + [0, 0, 0.008], yaw)))
        else:
            segs.append(HandSegment("retreat", 0.4, tcp_down(touch + [0, 0, 0.03], yaw)))
    return segs


_SCRIPTS: dict[str, Callable[[Task], list[HandSegment]]] = {
    "grasp_gear": _script_pick,
    "pick_shaft": _script_pick,
    "pick_peg": _script_pick,
    "mount_gear": _script_mount_gear,
    "insert_shaft": _script_insert_shaft,
    "slide_peg": _script_slide_peg,
    "press_pcb": _script_press_pcb,
}


def hand_script(task: Task) -> list[HandSegment]:
    """The teacher's nominal stage waypoints for ``task`` (true part poses, nominal timing)."""
    try:
        script = _SCRIPTS[task.name]
    except KeyError:
        raise ValueError(f"the teacher has no script for skill {task.name!r}; "
                         f"known: {sorted(_SCRIPTS)}") from None
    segs = script(task)
    names = STAGE_NAMES[task.name]
    seq = [s.stage for s in segs]
    # stage occurrences must follow STAGE_NAMES in order (a stage = a maximal run of segments)
    runs = [seq[0]] + [b for a, b in zip(seq, seq[1:]) if b != a]
    if tuple(runs) != names:
        raise RuntimeError(f"{task.name}: script stages {runs} differ from {names}")
    return segs


# ------------------------------------------------------------------------------------------
# The hand's trajectory at 1 kHz
# ------------------------------------------------------------------------------------------
def _apparent_inertia(task: Task) -> np.ndarray:
    """Diagonal (6) of the task-space inertia ``(J M^-1 J^T)^-1`` at the current configuration,
    world axes [kg, kg m^2] (the controller's Pinocchio model)."""
    kin = task.world.kinematics
    q = task.world.q
    J = kin.jacobian(q)
    M = kin.mass_matrix(q)
    Lam = np.linalg.inv(J @ np.linalg.solve(M, J.T))
    return np.diag(Lam).copy()


@dataclass
class _HandPlan:
    """The hand's set-point and impedance at every physics step."""

    pose: np.ndarray  # (n, 7)
    twist: np.ndarray  # (n, 6)
    accel: np.ndarray  # (n, 6)
    stage: np.ndarray  # (n,) index into the stage list
    K: np.ndarray  # (n, 6, 6)
    D: np.ndarray  # (n, 6, 6)
    gripper: dict = field(default_factory=dict)  # step -> (width, force)
    stages: list = field(default_factory=list)  # per-stage truth (for the metadata)


def _plan_hand(task: Task, segs: list[HandSegment], durations: np.ndarray, n: int, dt: float,
               rng: np.random.Generator, prm: TeacherParams, m_app: np.ndarray,
               aim: np.ndarray) -> tuple[_HandPlan, list]:
    """Sample the hand's set-point, twist, acceleration and impedance at 1 kHz (``n`` steps)."""
    names = STAGE_NAMES[task.name]
    R = _task_rotation(task)
    start = task.world.observe().tcp_pose
    pose = np.empty((n, 7))
    twist = np.zeros((n, 6))
    acc = np.zeros((n, 6))
    stage = np.empty(n, dtype=np.int64)
    gripper = {}
    bounds = np.concatenate([[0.0], np.cumsum(durations)])
    steps = np.round(bounds / dt).astype(int)
    steps[-1] = n
    # stage index of each segment: occurrences of STAGE_NAMES in order
    seg_stage = []
    si = 0
    for j, s in enumerate(segs):
        if j > 0 and s.stage != segs[j - 1].stage:
            si += 1
        seg_stage.append(si)
    prev = start.copy()
    draws = []
    for j, s in enumerate(segs):
        i0, i1 = steps[j], steps[j + 1]
        target = s.pose.copy()
        if s.aim:
            target[:2] += aim
        T = (i1 - i0) * dt
        k = np.arange(1, i1 - i0 + 1)
        u = k / (i1 - i0)
        m, dm, ddm = min_jerk(u, 2)
        dm, ddm = dm / T, ddm / T**2
        dp = target[:3] - prev[:3]
        dq = quat_log(quat_mul(target[3:], quat_conj(prev[3:])))
        P_ = prev[:3] + m[:, None] * dp
        V = dm[:, None] * dp
        A = ddm[:, None] * dp
        draw = {"segment": j, "stage": s.stage, "T": T}
        if s.free and np.linalg.norm(dp[:2]) + abs(dp[2]) > 1e-3:
            # lateral bow: sin(pi u) profile perpendicular to the motion, random size/direction
            d = dp / np.linalg.norm(dp)
            a = rng.normal(size=3)
            a -= d * (a @ d)
            a /= np.linalg.norm(a)
            b = rng.uniform(0.0, prm.path_bow) * a
            w = math.pi / T
            P_ += np.sin(math.pi * u)[:, None] * b
            V += (w * np.cos(math.pi * u))[:, None] * b
            A += (-(w**2) * np.sin(math.pi * u))[:, None] * b
            draw["bow_m"] = b.tolist()
        if s.wiggle:
            r = rng.uniform(*prm.wiggle_radius)
            f = rng.uniform(*prm.wiggle_freq)
            ph0 = rng.uniform(0, 2 * math.pi)
            t = u * T
            om = 2 * math.pi * f
            env, denv = np.sin(math.pi * u), (math.pi / T) * np.cos(math.pi * u)
            ddenv = -((math.pi / T) ** 2) * np.sin(math.pi * u)
            c, sn = np.cos(om * t + ph0), np.sin(om * t + ph0)
            P_[:, 0] += r * env * c
            P_[:, 1] += r * env * sn
            V[:, 0] += r * (denv * c - env * om * sn)
            V[:, 1] += r * (denv * sn + env * om * c)
            A[:, 0] += r * (ddenv * c - 2 * denv * om * sn - env * om**2 * c)
            A[:, 1] += r * (ddenv * sn + 2 * denv * om * c - env * om**2 * sn)
            draw.update(wiggle_radius_m=r, wiggle_hz=f, wiggle_phase=ph0)
        pose[i0:i1, :3] = P_
        pose[i0:i1, 3:] = quat_mul(quat_exp(m[:, None] * dq), prev[3:])
        twist[i0:i1, :3], twist[i0:i1, 3:] = V, dm[:, None] * dq
        acc[i0:i1, :3], acc[i0:i1, 3:] = A, ddm[:, None] * dq
        stage[i0:i1] = seg_stage[j]
        if s.gripper is not None:
            gripper[int(i0)] = (float(s.gripper), float(s.grip_force))
        draws.append(draw)
        prev = np.concatenate([target[:3], pose[i1 - 1, 3:]])

    # impedance per stage, ramped at the boundaries
    n_st = len(names)
    Kst = np.zeros((n_st, 6, 6))
    Dst = np.zeros((n_st, 6, 6))
    for i, name in enumerate(names):
        k = HAND_STIFFNESS[task.name][name].diag()
        for sl in (slice(0, 3), slice(3, 6)):
            kk = k[sl]
            m_axis = np.einsum("ji,j,ji->i", R, m_app[sl], R)  # apparent inertia per task axis
            Kst[i, sl, sl] = R @ np.diag(kk) @ R.T
            Dst[i, sl, sl] = R @ np.diag(2 * prm.damping_ratio * np.sqrt(kk * m_axis)) @ R.T
    K = Kst[stage].copy()
    D = Dst[stage].copy()
    ramp = max(1, int(round(prm.stiffness_ramp / dt)))
    change = np.flatnonzero(np.diff(stage)) + 1
    for c in change:
        a, b = stage[c - 1], stage[c]
        r = np.arange(1, min(ramp, n - c) + 1) / ramp
        K[c:c + len(r)] = Kst[a] + r[:, None, None] * (Kst[b] - Kst[a])
        D[c:c + len(r)] = Dst[a] + r[:, None, None] * (Dst[b] - Dst[a])
    stages = []
    for i, name in enumerate(names):
        idx = np.flatnonzero(stage == i)
        stages.append({
            "index": i, "name": name,
            "t_start": float(idx[0] * dt), "t_end": float((idx[-1] + 1) * dt),
            "K_trans": Kst[i, :3, :3].tolist(), "K_rot": Kst[i, 3:, 3:].tolist(),
            "D_trans": Dst[i, :3, :3].tolist(), "D_rot": Dst[i, 3:, 3:].tolist(),
            "k_task_frame": HAND_STIFFNESS[task.name][name].diag().tolist(),
        })
    plan = _HandPlan(pose, twist, acc, stage, K, D, gripper, stages)
    return plan, draws


def _tremor(n: int, dt: float, rng: np.random.Generator, prm: TeacherParams):
    """Narrow-band physiological tremor (n, 6): force [N] and torque [Nm], and its draws."""
    f0 = rng.uniform(*prm.tremor_f0)
    fr = rng.uniform(*prm.tremor_force_rms)
    tr = rng.uniform(*prm.tremor_torque_rms)
    band = (f0 - prm.tremor_halfwidth, f0 + prm.tremor_halfwidth)
    sos = signal.butter(2, band, btype="bandpass", fs=1.0 / dt, output="sos")
    warm = int(round(2.0 / dt))
    w = rng.standard_normal((n + warm, 6))
    x = signal.sosfilt(sos, w, axis=0)[warm:]
    x /= np.sqrt(np.mean(x**2, axis=0))
    x[:, :3] *= fr
    x[:, 3:] *= tr
    return x, {"f0_hz": f0, "band_hz": list(band), "force_rms_n": fr, "torque_rms_nm": tr}


# ------------------------------------------------------------------------------------------
# One demonstration
# ------------------------------------------------------------------------------------------
def demonstrate(task: Task, seed: int, params: TeacherParams | None = None) -> Demo:
    """Let the simulated teacher demonstrate ``task`` once; returns the recorded :class:`Demo`.

    ``task`` must be freshly made (robot at its start configuration, t = 0). The teacher's own
    random draws come from ``numpy.random.default_rng(seed)``. After the demonstration the hand
    holds its final set-point for ``task.settle`` seconds and the physical check runs;
    ``demo.meta["success"]`` and ``demo.meta["check"]`` hold its outcome (the caller decides
    whether to keep the demonstration).
    """
    prm = TeacherParams() if params is None else params
    rng = np.random.default_rng(seed)
    world = task.world
    dt = world.dt
    every = int(round(1.0 / (prm.record_hz * dt)))
    if abs(every * prm.record_hz * dt - 1.0) > 1e-9 or every < 2:
        raise ValueError(f"record_hz = {prm.record_hz} must divide the physics rate {1 / dt} Hz")
    half = every // 2
    if world.time != 0.0:
        raise ValueError("demonstrate() needs a fresh task (simulation time 0)")

    segs = hand_script(task)
    scale = rng.uniform(1 - prm.stage_time_jitter, 1 + prm.stage_time_jitter, len(segs))
    T_nom = float(task.T)
    T_m = T_nom * rng.uniform(1 - prm.duration_jitter, 1 + prm.duration_jitter)
    N = int(round(T_m * prm.record_hz))  # recorded samples
    n_path = (N - 1) * every  # physics steps spanned by the samples
    durations = np.array([s.T for s in segs]) * scale
    durations *= n_path * dt / durations.sum()
    ang = rng.uniform(0, 2 * math.pi)
    aim = prm.aim_error * math.sqrt(rng.uniform()) * np.array([math.cos(ang), math.sin(ang)])
    m_app = _apparent_inertia(task)
    n_sim = n_path + half  # a few ms beyond the last sample for the centred windows
    n_settle = int(round(task.settle / dt))
    plan, draws = _plan_hand(task, segs, durations, n_path, dt, rng, prm, m_app, aim)
    tremor, tremor_info = _tremor(n_sim + n_settle + 1, dt, rng, prm)

    world.set_teaching(True, prm.joint_damping)
    c_ff = prm.feedforward * m_app
    n_log = n_sim + 1
    L_pose = np.empty((n_log, 7))
    L_twist = np.empty((n_log, 6))
    L_wrench = np.empty((n_log, 6))
    L_hand = np.zeros((n_log, 6))
    L_grip = np.empty(n_log)
    rec_parts: dict[str, list] = {}

    def log(i, o):
        L_pose[i], L_twist[i], L_wrench[i], L_grip[i] = o.tcp_pose, o.tcp_twist, o.wrench, \
            o.gripper_width
        if i % every == 0 and i // every < N:
            for name, p in {**task.frames(), **task.part_poses()}.items():
                rec_parts.setdefault(name, []).append(np.asarray(p, dtype=float).copy())

    o = world.observe()
    log(0, o)
    last = n_path - 1
    F = np.zeros(6)
    for i in range(n_sim + n_settle):
        j = min(i, last)
        if i in plan.gripper:
            world.set_gripper(*plan.gripper[i])
        hp, ht, ha = plan.pose[j], plan.twist[j], plan.accel[j]
        if i > last:
            ht, ha = np.zeros(6), np.zeros(6)
        e = np.empty(6)
        e[:3] = hp[:3] - o.tcp_pose[:3]
        e[3:] = quat_log(quat_mul(hp[3:], quat_conj(o.tcp_pose[3:])))
        F = plan.K[j] @ e + plan.D[j] @ (ht - o.tcp_twist) + c_ff * ha + tremor[i]
        world.apply_tcp_wrench(F, below_sensor=False)
        world.step(1)
        o = world.observe()
        if i + 1 < n_log:
            L_hand[i] = F
            log(i + 1, o)
    L_hand[n_log - 1] = F
    success, reason, metrics = task.check()
    world.apply_tcp_wrench(np.zeros(6))

    # --- decimate to 100 Hz --------------------------------------------------------------
    idx = np.arange(N) * every
    lo = np.maximum(idx - half, 0)
    hi = np.minimum(idx + half, n_log - 1)
    csum = lambda a: np.concatenate([np.zeros((1,) + a.shape[1:]), np.cumsum(a, axis=0)])  # noqa: E731
    box = lambda a: (csum(a)[hi + 1] - csum(a)[lo]) / (hi - lo + 1)[:, None]  # noqa: E731
    # the hand's wrench L_hand[i] acts during step i -> i+1: centre it like the sensor's
    wrench = box(L_wrench)
    hand_w = box(L_hand)
    accel = (L_twist[hi] - L_twist[lo]) / ((hi - lo) * dt)[:, None]
    pose = L_pose[idx].copy()
    pose[:, 3:] /= np.linalg.norm(pose[:, 3:], axis=1, keepdims=True)
    hidx = np.minimum(idx, n_path - 1)
    hand_pose = plan.pose[hidx].copy()
    hand_pose[:, 3:] /= np.linalg.norm(hand_pose[:, 3:], axis=1, keepdims=True)
    parts = {}
    for name, lst in rec_parts.items():
        arr = np.array(lst)
        arr[:, 3:] /= np.linalg.norm(arr[:, 3:], axis=1, keepdims=True)
        parts[name] = arr
    t = np.arange(N) / prm.record_hz

    meta = {
        "skill": task.name,
        "source": "lfd.sim.teacher",
        "seed": int(seed),
        "task_seed": int(task.seed),
        "T_nominal": T_nom,
        "duration": float((N - 1) / prm.record_hz),
        "stage_names": list(STAGE_NAMES[task.name]),
        "frames": list(task.frame_names),
        "success": bool(success),
        "check": {"success": bool(success), "reason": reason, "metrics": metrics},
        "task": dict(task.info),
        "record_hz": prm.record_hz,
        "physics_hz": 1.0 / dt,
        "accel_estimate": "(v(t+5ms) - v(t-5ms)) / 10ms from the 1 kHz twist (one-sided at "
                          "the ends): mean true acceleration over the centred sample interval",
        "wrench_filter": "wrist F/T (world, tool gravity removed, environment on tool), "
                         "boxcar mean over t +- 5 ms of the 1 kHz sensor",
        "teacher": {
            "params": prm.to_dict(),
            "stages": plan.stages,
            "push_force_target_n": PUSH_FORCE.get(task.name),
            "apparent_inertia_diag": m_app.tolist(),
            "tremor": tremor_info,
            "aim_error_m": aim.tolist(),
            "timing": {"T_m": float(n_path * dt), "stage_scale": scale.tolist(),
                       "segment_durations": durations.tolist()},
            "segments": draws,
        },
    }
    stiff = plan.K[hidx]
    return Demo(t, pose, L_twist[idx].copy(), accel, wrench, parts, L_grip[idx].copy(),
                plan.stage[hidx].copy(), meta,
                extras={"hand_pose": hand_pose, "hand_wrench": hand_w, "hand_stiffness": stiff})
