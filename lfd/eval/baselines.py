"""Baselines of the paper's comparison (Sec. VI-C, Table II, Fig. 8): demo-replay and manual.

Two methods, registered in :data:`lfd.eval.trials.METHODS` (``method(task, seed) -> dict``):

``replay`` -- demo-replay
    Replay ONE recorded demonstration: its TCP poses and twists (100 Hz, interpolated to the
    1 kHz control rate) and its gripper actions, at the DEFAULT stiffness of the paper
    (``K = 400 N/m``, ``40 Nm/rad``, :data:`DEFAULT_K`) with the controller's damping rule, the
    one of every method (modal critical damping w.r.t. the arm's task inertia,
    :mod:`lfd.sim.impedance`; the paper's ``D = 40`` is critical for a unit mass only). The
    demonstration is chosen per trial from the skill's dataset
    (``data/demos/<skill>/demo_*.npz``) by a seeded draw (:func:`select_demo`; the file is recorded
    in the trial's ``method_out``). What is
    replayed is the measured motion of the kinesthetic teacher, tremor and hesitations
    included (paper: "raw human demonstrations are quite shaky ... replaying such small
    unnecessary movements are often harmful"), and NOT the force: where the teacher pushed
    (click, pins, latch), the recorded pose stopped at the contact, so the replayed reference
    stops there too and the default stiffness pushes with only ``K`` times the tracking error.

    Re-targeting. The paper did not move the parts between demonstration and execution; our
    trials jitter the fixture by a few mm and degrees (and slide_peg's unseen teeth angle, which
    no frame carries: a replayed twist was right for its demonstration's teeth only), so a replay
    in world coordinates would miss for a reason the paper never had. The recorded poses are
    therefore expressed in the skill's task frame (``global`` or ``object``, the non-robot frame
    of :attr:`Task.frame_names`) at the start of the demonstration and mapped to the same frame
    of the trial (:func:`retarget`): ``x' = F_trial F_demo^-1 x``, twists rotated alike. As a
    replay on a real robot does, the robot first moves to the (re-targeted) first pose of the
    demonstration (min-jerk lead-in, :func:`lead_in_duration`), then plays it back.

``manual`` -- hand-programmed skill (Johannsmeier et al. 2019)
    What a robot programmer writes for insert_shaft and slide_peg (the paper programs only
    these two; other skills raise :class:`NotApplicable`, reported by the evaluator as N/A):
    a few waypoints placed relative to the perceived task frames from the nominal drawing
    dimensions of the parts (:mod:`lfd.sim.tasks.params` and the scene modules' constants, the
    nominal grasp of the part in the hand; never the trial's true grasp offset nor the
    oracle's plan), a stiffness per stage chosen by hand (stiff push for the click, compliant
    rotation while twisting), force obtained by a target BEYOND the contact
    (``x_d = x_contact - F / K``), and LINEAR interpolation between waypoints at constant
    velocity (position linear, orientation along the geodesic at constant angular rate): the
    reference has corners and velocity steps at the waypoints and stiffness steps at the stage
    changes, the "zig-zag pattern with harsh transitions" of the paper's Fig. 8.

Traces for Fig. 8: :func:`record_trace` runs one trial of ANY registered method (also ``ours``)
and returns the executed TCP trajectory sampled at 100 Hz (:class:`BaselineTrace`), with
:meth:`BaselineTrace.plane` for the paper's projections (y-z for insert_shaft, x-z for slide_peg).

Determinism: everything depends only on the trial seed (the scene) and, for ``replay``, on the
dataset files; no global random state is used.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from lfd.demo import Demo
from lfd.eval.methods import get_method, register
from lfd.manifolds import (
    min_jerk,
    pose_inv,
    pose_mul,
    quat_conj,
    quat_exp,
    quat_log,
    quat_mul,
    quat_to_matrix,
    yaw_of,
)
from lfd.paths import DEMO_ROOT_ENV, demo_root
from lfd.sim.impedance import DEFAULT_STIFFNESS_DIAGONAL
from lfd.sim.oracle import play_samples
from lfd.sim.robot import GRASP_FORCE_MAX
from lfd.sim.tasks import insert_shaft as insert_shaft_scene
from lfd.sim.tasks import make
from lfd.sim.tasks import params as P
from lfd.sim.tasks import slide_peg as slide_peg_scene
from lfd.sim.tasks.common import hand_pose_in_tcp, pose_from, quat_yaw

__all__ = [
    "DEFAULT_K",
    "MANUAL_SKILLS",
    "EVALUATION_METHODS",
    "NotApplicable",
    "Waypoint",
    "ManualProgram",
    "manual_program",
    "linear_reference",
    "run_manual",
    "select_demo",
    "load_skill_demos",
    "task_frame_name",
    "retarget",
    "gripper_events",
    "lead_in_duration",
    "run_replay",
    "method_replay",
    "method_manual",
    "BaselineTrace",
    "record_trace",
]

#: Default stiffness of the demo-replay (paper Sec. VI-B: K = 400, D = 40 "with appropriate
#: dimensions"; rotation 40 Nm/rad, see :data:`lfd.sim.impedance.DEFAULT_ROTATIONAL_STIFFNESS`).
DEFAULT_K = DEFAULT_STIFFNESS_DIAGONAL

#: Skills with a manual program (paper Table II: manual N/A for press_pcb and mount_gear).
MANUAL_SKILLS: tuple[str, ...] = ("insert_shaft", "slide_peg")

class NotApplicable(ValueError):
    """The method has no program for this skill (reported as N/A, as in the paper's Table II)."""


# ==========================================================================================
# Small pose helpers (batched)
# ==========================================================================================
def _pose_error(a: np.ndarray, b: np.ndarray) -> tuple[float, float]:
    """Distance [m] and rotation angle [rad] from pose ``a`` to pose ``b``."""
    return (float(np.linalg.norm(b[:3] - a[:3])),
            float(np.linalg.norm(quat_log(quat_mul(b[3:], quat_conj(a[3:]))))))


def _block_rotate(k6: np.ndarray, R: np.ndarray) -> np.ndarray:
    """6x6 stiffness ``blockdiag(R diag(k_t) R^T, R diag(k_r) R^T)`` of a diagonal stiffness
    ``k6`` given in a frame of rotation ``R`` (task-frame axes -> world)."""
    K = np.zeros((6, 6))
    K[:3, :3] = R @ np.diag(k6[:3]) @ R.T
    K[3:, 3:] = R @ np.diag(k6[3:]) @ R.T
    return 0.5 * (K + K.T)


# ==========================================================================================
# Manual programs (Johannsmeier et al. 2019 style)
# ==========================================================================================
@dataclass(frozen=True)
class Waypoint:
    """One hand-placed waypoint: the TCP pose ``pose`` (7, world) reached at the end of a
    LINEAR segment of duration ``T`` [s] from the previous waypoint, with the stiffness ``K``
    (6x6, world) switched on at the segment's start, in stage ``label``."""

    pose: np.ndarray
    T: float
    K: np.ndarray
    label: str


@dataclass
class ManualProgram:
    """A manual skill: the waypoints and the designer's parameters (for the record)."""

    skill: str
    waypoints: list[Waypoint]
    params: dict = field(default_factory=dict)

    @property
    def duration(self) -> float:
        return float(sum(w.T for w in self.waypoints))


def _k(trans: float | Sequence[float], rot: float | Sequence[float]) -> np.ndarray:
    return np.concatenate([np.broadcast_to(np.asarray(trans, float), 3),
                           np.broadcast_to(np.asarray(rot, float), 3)])


#: Hand-tuned stiffness per stage of the manual programs, diagonal in the task frame
#: (translation x, y, z [N/m], rotation about x, y, z [Nm/rad]). Free-space moves are firm for
#: accurate positioning; insertion is compliant laterally (the chamfer and the hole guide the
#: part) and firm along the axis; the shaft's click gets a stiff push. The peg's twist and push
#: are free to turn about the axis (0.02 Nm/rad: the chamfers' torque under the 10 N push is
#: ~0.02 Nm and must turn the peg up to ~35 deg), upright about x, y.
MANUAL_STIFFNESS: dict[str, dict[str, np.ndarray]] = {
    "insert_shaft": {
        "approach": _k(1000.0, 60.0),
        "contact": _k([600.0, 600.0, 800.0], 50.0),
        "insert": _k([250.0, 250.0, 800.0], 25.0),
        "push": _k([1500.0, 1500.0, 3000.0], 80.0),
    },
    "slide_peg": {
        "approach": _k(1000.0, 60.0),
        "attach": _k([300.0, 300.0, 600.0], 40.0),
        "slide": _k([300.0, 300.0, 600.0], 40.0),
        "twist": _k([300.0, 300.0, 1000.0], [40.0, 40.0, 0.02]),
        "push": _k([300.0, 300.0, 800.0], [40.0, 40.0, 0.02]),
    },
}

#: Force [N] the manual programs aim for where the skill must push: above the click's 35 N
#: (+10 %) breakaway for the shaft, above the washer's 5 N (+10 %) for the peg, with margin.
MANUAL_FORCE: dict[str, float] = {"insert_shaft": 50.0, "slide_peg": 10.0}


def _frame_yaw(frame: np.ndarray) -> float:
    return yaw_of(frame[3:])


def _manual_insert_shaft(task) -> ManualProgram:
    """insert_shaft: approach above the gear, contact at the hole, insert compliantly down to
    the plunger, stiff push beyond it (waypoints in the perceived ``global`` frame: the casing,
    origin on the hole axis at the table, z up)."""
    GEAR_Z0, GRASP_FROM_TOP = insert_shaft_scene.GEAR_Z0, insert_shaft_scene.GRASP_FROM_TOP

    F = task.frames()["global"]
    yaw = _frame_yaw(F)
    R = quat_to_matrix(quat_yaw(yaw))
    K = {s: _block_rotate(k, R) for s, k in MANUAL_STIFFNESS["insert_shaft"].items()}
    # nominal grasp: shaft upright in the hand, tip SHAFT_LENGTH - GRASP_FROM_TOP below the TCP
    shaft_in_tcp = hand_pose_in_tcp(P.SHAFT_LENGTH - GRASP_FROM_TOP)

    def tcp_for_tip(z: float) -> np.ndarray:
        # the shaft upright on the hole axis, tip at height z of the frame, yaw of the frame
        tip = pose_mul(F, pose_from([0.0, 0.0, z]))
        return pose_mul(tip, pose_inv(shaft_in_tcp))

    gear_top = GEAR_Z0 + P.GEAR_HEIGHT
    hole_top = P.CASING_TOP
    plunger = P.CASING_TOP - P.HOLE_DEPTH
    f_push = MANUAL_FORCE["insert_shaft"]
    kz_push = MANUAL_STIFFNESS["insert_shaft"]["push"][2]
    z_push = plunger - P.SHAFT_CLICK_TRAVEL - f_push / kz_push  # target beyond the contact
    wps = [
        Waypoint(tcp_for_tip(gear_top + 0.008), 1.2, K["approach"], "approach"),
        Waypoint(tcp_for_tip(hole_top + 0.003), 0.9, K["contact"], "contact"),
        Waypoint(tcp_for_tip(plunger + 0.003), 1.5, K["insert"], "insert"),
        Waypoint(tcp_for_tip(z_push), 1.0, K["push"], "push"),
    ]
    return ManualProgram("insert_shaft", wps, {
        "frame": "global", "push_force_n": f_push, "push_stiffness_n_per_m": kz_push,
        "tip_depth_below_tcp_m": P.SHAFT_LENGTH - GRASP_FROM_TOP})


def _manual_slide_peg(task) -> ManualProgram:
    """slide_peg: approach above the shaft, attach, slide down to just above the ribs, push
    lightly onto the teeth with a compliant rotation about the axis (the chamfered teeth ends
    turn the peg into the nearest gap: the programmer does not know the teeth angle, a camera
    does not see it), push the washer lightly (waypoints in the perceived ``object`` frame:
    the shaft's top, with the casing's orientation)."""
    GRASP_FROM_TOP, RIB_TOP = slide_peg_scene.GRASP_FROM_TOP, slide_peg_scene.RIB_TOP
    SHAFT_TOP, WASHER_TOP = slide_peg_scene.SHAFT_TOP, slide_peg_scene.WASHER_TOP

    Fo = task.frames()["object"]
    yaw = _frame_yaw(Fo)  # the keys stay along the casing's axes, as the peg was picked
    R = quat_to_matrix(quat_yaw(yaw))
    K = {s: _block_rotate(k, R) for s, k in MANUAL_STIFFNESS["slide_peg"].items()}
    peg_in_tcp = hand_pose_in_tcp(P.PEG_LENGTH - GRASP_FROM_TOP)
    axis = Fo[:3]  # the shaft's axis passes through the object frame's origin (vertical)
    top_z = Fo[2]

    def tcp_for_peg(bottom_above_top: float) -> np.ndarray:
        peg = pose_from([axis[0], axis[1], top_z + bottom_above_top], quat=quat_yaw(yaw))
        return pose_mul(peg, pose_inv(peg_in_tcp))

    rib = RIB_TOP - SHAFT_TOP
    flank = rib - 0.5 * (P.PEG_RIB_ROOF + P.PEG_KEY_ROOF)  # key tips on the rib flanks
    washer = WASHER_TOP - SHAFT_TOP
    f_push = MANUAL_FORCE["slide_peg"]
    kz_twist = MANUAL_STIFFNESS["slide_peg"]["twist"][2]
    kz_push = MANUAL_STIFFNESS["slide_peg"]["push"][2]
    z_push = washer - P.PEG_LATCH_TRAVEL - f_push / kz_push  # beyond the washer's contact
    # the light push onto the chamfers is held while they turn the peg (slowly: the torque is
    # ~0.02 Nm), then the push down the ribs to the washer
    wps = [
        Waypoint(tcp_for_peg(0.006), 0.7, K["approach"], "approach"),
        Waypoint(tcp_for_peg(-0.006), 0.5, K["attach"], "attach"),
        Waypoint(tcp_for_peg(rib + 0.002), 0.7, K["slide"], "slide"),
        Waypoint(tcp_for_peg(flank - f_push / kz_twist), 0.4, K["twist"], "twist"),
        Waypoint(tcp_for_peg(flank - f_push / kz_twist), 1.8, K["twist"], "twist"),
        Waypoint(tcp_for_peg(z_push), 1.2, K["push"], "push"),
    ]
    return ManualProgram("slide_peg", wps, {
        "frame": "object", "push_force_n": f_push, "push_stiffness_n_per_m": kz_push,
        "twist_rot_stiffness_nm_per_rad": float(MANUAL_STIFFNESS["slide_peg"]["twist"][5]),
        "peg_bottom_below_tcp_m": P.PEG_LENGTH - GRASP_FROM_TOP})


_MANUAL = {"insert_shaft": _manual_insert_shaft, "slide_peg": _manual_slide_peg}


def manual_program(task) -> ManualProgram:
    """The hand-written program of ``task``'s skill from its perceived frames.

    Raises :class:`NotApplicable` for skills without a manual program (all but
    :data:`MANUAL_SKILLS`, as in the paper's Table II)."""
    try:
        build = _MANUAL[task.name]
    except KeyError:
        raise NotApplicable(
            f"manual: no hand-programmed skill for {task.name!r} (programmed: "
            f"{', '.join(MANUAL_SKILLS)}; the paper's Table II reports N/A for the others)"
        ) from None
    return build(task)


def linear_reference(start: np.ndarray, waypoints: Sequence[Waypoint], dt: float,
                     hold: float = 0.0) -> dict[str, np.ndarray]:
    """Piecewise-linear reference through ``waypoints`` from ``start``, sampled every ``dt``.

    Segment ``j`` runs from waypoint ``j - 1`` (``start`` for ``j = 0``) to waypoint ``j`` in
    ``n_j = round(T_j / dt)`` steps: position ``p = p0 + (i / n_j)(p1 - p0)`` and orientation
    ``q = exp((i / n_j) log(q1 q0^-1)) q0`` for ``i = 1 .. n_j``, with the constant twist
    ``((p1 - p0) / T_j, log(q1 q0^-1) / T_j)`` (zero acceleration). ``hold`` seconds of the last
    waypoint (zero twist) are appended. Returns ``t`` (n,), ``pose`` (n, 7), ``twist`` (n, 6),
    ``K`` (n, 6, 6) and ``segment`` (n,) (index of the waypoint being approached; ``len``
    waypoints for the hold).
    """
    if not waypoints:
        raise ValueError("linear_reference: no waypoints")
    prev = np.asarray(start, dtype=float)
    poses, twists, Ks, segs = [], [], [], []
    for j, wp in enumerate(waypoints):
        if not (math.isfinite(wp.T) and wp.T > 0):
            raise ValueError(f"waypoint {j} ({wp.label}): duration must be > 0, got {wp.T}")
        n = max(1, int(round(wp.T / dt)))
        T = n * dt
        s = (np.arange(1, n + 1) / n)[:, None]
        dp = wp.pose[:3] - prev[:3]
        dq = quat_log(quat_mul(wp.pose[3:], quat_conj(prev[3:])))
        pos = prev[:3] + s * dp
        quat = quat_mul(quat_exp(s * dq), prev[3:])
        poses.append(np.concatenate([pos, quat], axis=1))
        twists.append(np.tile(np.concatenate([dp, dq]) / T, (n, 1)))
        Ks.append(np.broadcast_to(wp.K, (n, 6, 6)))
        segs.append(np.full(n, j))
        prev = np.concatenate([wp.pose[:3], poses[-1][-1, 3:]])
    nh = int(round(hold / dt))
    if nh > 0:
        poses.append(np.tile(prev, (nh, 1)))
        twists.append(np.zeros((nh, 6)))
        Ks.append(np.broadcast_to(waypoints[-1].K, (nh, 6, 6)))
        segs.append(np.full(nh, len(waypoints)))
    pose = np.concatenate(poses)
    return {"t": dt * np.arange(1, len(pose) + 1), "pose": pose,
            "twist": np.concatenate(twists), "K": np.concatenate(Ks),
            "segment": np.concatenate(segs)}


def run_manual(task) -> dict:
    """Execute the manual program of ``task`` for the skill's duration ``task.T`` (the last
    waypoint is held for the remaining time); the evaluator then settles and checks.

    Returns the method record: waypoint labels and times, the designer's parameters."""
    prog = manual_program(task)
    w = task.world
    hold = max(0.0, task.T - prog.duration)
    ref = linear_reference(w.observe().tcp_pose, prog.waypoints, w.dt, hold)
    last_seg = -1
    for i in range(len(ref["t"])):
        seg = int(ref["segment"][i])
        K = ref["K"][i] if seg != last_seg else None  # stiffness switches at a segment start
        last_seg = seg
        w.command(ref["pose"][i], ref["twist"][i], None, K)
        w.step()
    return {"program": prog.skill, "duration_s": prog.duration + hold,
            "stages": [wp.label for wp in prog.waypoints],
            "segment_T_s": [wp.T for wp in prog.waypoints], **prog.params}


def method_manual(task, seed: int) -> dict:
    """Evaluation method ``manual`` (see the module docstring)."""
    return run_manual(task)


#: The evaluator reports other skills as N/A without building their scenes.
method_manual.applies_to = frozenset(MANUAL_SKILLS)


# ==========================================================================================
# Demo-replay
# ==========================================================================================
_DEMO_CACHE: dict[tuple[str, str], list[tuple[str, Demo]]] = {}


def load_skill_demos(skill: str, root: str | Path | None = None) -> list[tuple[str, Demo]]:
    """``(file name, Demo)`` of every ``demo_*.npz`` of ``skill`` under ``root`` (sorted by
    name; cached per process)."""
    root = demo_root() if root is None else Path(root)
    key = (str(root.resolve()), skill)
    if key not in _DEMO_CACHE:
        d = root / skill
        files = sorted(d.glob("demo_*.npz")) if d.is_dir() else []
        if not files:
            raise FileNotFoundError(
                f"replay: no demonstrations of {skill!r} in {d} (generate them with "
                f"`lfd demos {skill}`, or set ${DEMO_ROOT_ENV})")
        demos = [(f.name, Demo.load(f)) for f in files]
        for name, demo in demos:
            if demo.skill not in (None, skill):
                raise ValueError(f"replay: {d / name} is a demonstration of {demo.skill!r}, "
                                 f"not {skill!r}")
        _DEMO_CACHE[key] = demos
    return _DEMO_CACHE[key]


def select_demo(n_demos: int, seed: int) -> int:
    """Index of the demonstration replayed in the trial of ``seed``: a uniform draw from
    ``SeedSequence([seed, 0x7E91A7])`` (a stream of its own, independent of the scene's), so
    that over many trials every demonstration is replayed about equally often."""
    if n_demos < 1:
        raise ValueError("select_demo: no demonstrations")
    rng = np.random.default_rng(np.random.SeedSequence([int(seed), 0x7E91A7]))
    return int(rng.integers(n_demos))


def task_frame_name(task) -> str:
    """The skill's task frame besides ``robot`` (paper Table I): ``global`` or ``object``."""
    names = [f for f in task.frame_names if f != "robot"]
    if not names:
        raise ValueError(f"{task.name}: no task frame besides 'robot' in {task.frame_names}")
    return names[0]


def retarget(demo: Demo, frame: str, new_frame: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The demonstration's poses and twists moved with task frame ``frame``.

    With ``F_d`` the frame's pose at the demonstration's first sample (``demo.parts[frame]``)
    and ``F`` = ``new_frame``, every pose becomes ``F F_d^-1 x`` and every twist is rotated by
    the rotation of ``F F_d^-1``: the motion keeps its pose relative to the frame. Returns
    ``(pose (T, 7), twist (T, 6))``."""
    if frame not in demo.parts:
        raise ValueError(f"replay: the demonstration has no recorded frame {frame!r} "
                         f"(parts: {sorted(demo.parts)})")
    rel = pose_mul(np.asarray(new_frame, float), pose_inv(demo.parts[frame][0]))
    R = quat_to_matrix(rel[3:])
    pose = np.empty_like(demo.pose)
    pose[:, :3] = demo.pose[:, :3] @ R.T + rel[:3]
    pose[:, 3:] = quat_mul(rel[3:], demo.pose[:, 3:])
    pose[:, 3:] /= np.linalg.norm(pose[:, 3:], axis=1, keepdims=True)
    twist = np.concatenate([demo.twist[:, :3] @ R.T, demo.twist[:, 3:] @ R.T], axis=1)
    return pose, twist


#: Gripper actions are read from the recorded finger opening: a change of more than this much
#: [m] from the opening after the previous action is an action (grasp or release).
GRIPPER_EVENT_DELTA = 0.002


def gripper_events(t: np.ndarray, width: np.ndarray | None) -> list[tuple[float, float, float]]:
    """Gripper commands ``(time, width, force)`` recovered from a recorded opening.

    The demonstration stores the measured opening, not the button presses. An action starts at
    the last sample before the opening leaves its current level by more than
    :data:`GRIPPER_EVENT_DELTA`: a closing is replayed as a Franka ``grasp`` (command width 0
    with the hand's full force :data:`lfd.sim.robot.GRASP_FORCE_MAX`: the fingers stop on the
    part and squeeze it), an opening as a ``move`` to the largest opening reached before the
    next action. For the forceful skills the part is held throughout: no action."""
    if width is None or len(width) < 2:
        return []
    width = np.asarray(width, float)
    events = []
    level = width[0]
    k0 = 0
    i = 1
    while i < len(width):
        if abs(width[i] - level) > GRIPPER_EVENT_DELTA:
            closing = width[i] < level
            start = k0 + int(np.flatnonzero(np.abs(width[k0:i + 1] - level) <= 2e-4)[-1])
            # follow the motion until the opening stops changing
            j = i
            while j + 1 < len(width) and abs(width[j + 1] - width[j]) > 1e-5:
                j += 1
            if closing:
                events.append((float(t[start]), 0.0, GRASP_FORCE_MAX))
            else:
                events.append((float(t[start]), float(width[i:j + 1].max()), GRASP_FORCE_MAX))
            level = width[j]
            k0 = j
            i = j + 1
        else:
            i += 1
    return events


#: Lead-in to the demonstration's first pose: speed limits of the min-jerk move [m/s, rad/s]
#: and its bounds [s] (0 when already there within 0.5 mm and 0.5 deg).
LEAD_IN_SPEED = (0.05, 0.5)
LEAD_IN_BOUNDS = (0.3, 1.5)


def lead_in_duration(current: np.ndarray, first: np.ndarray) -> float:
    """Duration [s] of the move from ``current`` to the replay's ``first`` pose:
    ``max(d / 0.05 m/s, angle / 0.5 rad/s)`` clipped to [0.3, 1.5] s; 0 if closer than
    0.5 mm and 0.5 deg."""
    d, a = _pose_error(current, first)
    if d < 5e-4 and a < math.radians(0.5):
        return 0.0
    T = max(d / LEAD_IN_SPEED[0], a / LEAD_IN_SPEED[1])
    return float(min(max(T, LEAD_IN_BOUNDS[0]), LEAD_IN_BOUNDS[1]))


def run_replay(task, demo: Demo, K: np.ndarray = DEFAULT_K) -> dict:
    """Replay ``demo`` on ``task`` at stiffness ``K`` (6, diagonal; default :data:`DEFAULT_K`,
    the controller's damping rule), re-targeted to the trial's task frame (:func:`retarget`),
    after a min-jerk lead-in to its first pose. Poses are interpolated between the 100 Hz samples
    (position linearly, orientation along the geodesic), the recorded twists linearly; no
    acceleration feed-forward. Gripper actions from :func:`gripper_events`."""
    if demo.skill not in (None, task.name):
        raise ValueError(f"replay: demonstration of {demo.skill!r} for task {task.name!r}")
    w = task.world
    frame = task_frame_name(task)
    pose, twist = retarget(demo, frame, task.frames()[frame])
    t = demo.t - demo.t[0]
    K = np.asarray(K, dtype=float)
    # lead-in: current pose -> first pose of the demonstration
    x0 = w.observe().tcp_pose
    T_lead = lead_in_duration(x0, pose[0])
    n_lead = int(round(T_lead / w.dt))
    if n_lead:
        dq = quat_log(quat_mul(pose[0, 3:], quat_conj(x0[3:])))
        dp = pose[0, :3] - x0[:3]
        for i in range(1, n_lead + 1):
            s, ds = min_jerk(i / n_lead, 1)
            ref = np.concatenate([x0[:3] + s * dp, quat_mul(quat_exp(s * dq), x0[3:])])
            w.command(ref, np.concatenate([dp, dq]) * ds / T_lead, None, K)
            w.step()
    # playback
    events = gripper_events(t, demo.gripper)
    play_samples(w, t, pose, lambda j, a: (1 - a) * twist[j] + a * twist[j + 1], events, K)
    shift = pose_mul(task.frames()[frame], pose_inv(demo.parts[frame][0]))
    d, ang = _pose_error(pose_from([0, 0, 0]), shift)
    return {"frame": frame, "lead_in_s": T_lead, "replay_s": float(t[-1]),
            "gripper_actions": len(events), "frame_shift_mm": round(1e3 * d, 3),
            "frame_rotation_deg": round(math.degrees(ang), 3),
            "stiffness": K.tolist()}


def method_replay(task, seed: int) -> dict:
    """Evaluation method ``replay``: the demonstration of :func:`select_demo` (seeded) replayed
    with :func:`run_replay`; the record names the file."""
    demos = load_skill_demos(task.name)
    i = select_demo(len(demos), seed)
    name, demo = demos[i]
    out = run_replay(task, demo)
    return {"demo_file": name, "demo_index": i, "n_demos": len(demos),
            "demo_task_seed": demo.meta.get("task_seed"), **out}


#: Methods of this module by evaluation name (registered in :data:`lfd.eval.methods.METHODS`).
EVALUATION_METHODS = {"replay": method_replay, "manual": method_manual}
for _name, _fn in EVALUATION_METHODS.items():
    register(_name, _fn)


# ==========================================================================================
# Executed trajectories (Fig. 8)
# ==========================================================================================
@dataclass
class BaselineTrace:
    """Executed TCP trajectory of one trial: ``t`` (n,) [s] from the method's start, ``pose``
    (n, 7) (the robot's report), ``target`` (n, 7) (the impedance set-point), ``wrench``
    (n, 6), and the trial's outcome."""

    skill: str
    method: str
    seed: int
    t: np.ndarray
    pose: np.ndarray
    target: np.ndarray
    wrench: np.ndarray
    success: bool
    reason: str
    metrics: dict
    method_out: dict

    def plane(self, axes: str = "yz", frame: np.ndarray | None = None,
              which: str = "pose") -> np.ndarray:
        """Projection (n, 2) of the positions on two axes (``"yz"``, ``"xz"``, ...), in the
        world or, with ``frame`` (7), in that frame (e.g. the task frame, so that trials with
        different part poses overlay). ``which``: ``"pose"`` or ``"target"``."""
        idx = ["xyz".index(c) for c in axes]
        if len(idx) != 2:
            raise ValueError(f"axes must name two of x, y, z, got {axes!r}")
        p = getattr(self, which)[:, :3]
        if frame is not None:
            frame = np.asarray(frame, float)
            p = (p - frame[:3]) @ quat_to_matrix(frame[3:])
        return p[:, idx]


def record_trace(skill: str, method: str, seed: int, hz: float = 100.0,
                 settle: bool = True) -> BaselineTrace:
    """Run one trial of ``method`` (any method of :data:`lfd.eval.trials.METHODS`) on the scene of
    ``seed`` and return its executed trajectory sampled at ``hz`` (also through the evaluator's
    settling time if ``settle``), with the physical check's outcome."""
    from lfd.eval import trials  # noqa: F401  # deferred: trials imports this module; registers all
    fn = get_method(method)
    applies = getattr(fn, "applies_to", None)
    if applies is not None and skill not in applies:
        raise NotApplicable(f"{method}: not applicable to {skill!r}")
    task = make(skill, seed)
    w = task.world
    every = max(1, int(round(1.0 / (hz * w.dt))))
    t0 = w.time
    buf: dict[str, list] = {"t": [], "pose": [], "target": [], "wrench": []}
    count = [0]

    def sample(world) -> None:
        if count[0] % every == 0:
            o = world.observe()
            buf["t"].append(o.time - t0)
            buf["pose"].append(o.tcp_pose)
            buf["target"].append(world.controller.target_pose)
            buf["wrench"].append(o.wrench)
        count[0] += 1

    o = w.observe()
    buf["t"].append(0.0)
    buf["pose"].append(o.tcp_pose)
    buf["target"].append(w.controller.target_pose)
    buf["wrench"].append(o.wrench)
    count[0] = 1
    w.post_hooks.append(sample)
    out = fn(task, seed) or {}
    if settle:
        task.run()
    w.post_hooks.remove(sample)
    ok, reason, metrics = task.check()
    return BaselineTrace(skill, method, int(seed), np.array(buf["t"]), np.array(buf["pose"]),
                 np.array(buf["target"]), np.array(buf["wrench"]), bool(ok), reason, metrics,
                 out)
