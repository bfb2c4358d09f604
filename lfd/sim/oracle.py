"""Oracle controllers: scripted stage sequences that use the TRUE part poses of a trial.

Each skill's plan is a list of :class:`Segment` s: minimum-jerk motion (position: quintic
``10 s^3 - 15 s^4 + 6 s^5``; orientation: the same profile along the geodesic) from the previous
segment's target to the segment's target, with a per-stage stiffness, and an optional gripper
command at the segment's start. The force a stage needs is obtained by commanding the
reference *beyond* the contact: ``x_d = x_contact - F / K`` along the push direction (e.g.
``z_d = seat - 45 N / 3000 N/m`` for the shaft's click). The impedance controller
(:mod:`lfd.sim.impedance`) tracks the reference through :meth:`lfd.sim.world.World.command`.

The oracle is the upper bound of what any method can do in a scene; it is also the source of the
``pose-oracle`` baseline of :mod:`lfd.eval.trials`: replay, at the default stiffness, of the poses
the oracle's own run went through (:func:`replay_poses`).

Every plan fits in the skill's nominal duration ``task.T`` (paper Table I).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np

from lfd.manifolds import (
    min_jerk,
    quat_conj,
    quat_exp,
    quat_log,
    quat_mul,
    slerp,
    tangent_diagonal,
)
from lfd.sim.impedance import DEFAULT_STIFFNESS_DIAGONAL
from lfd.sim.tasks import params as P
from lfd.sim.tasks.common import Task, tcp_down
from lfd.sim.tasks.slide_peg import RIB_TOP, SHAFT_TOP, WASHER_TOP

__all__ = [
    "Segment",
    "Recording",
    "execute",
    "plan",
    "run_oracle",
    "replay_poses",
    "play_samples",
    "PLANNERS",
    "DEFAULT_K",
]

#: Default stiffness of the pose-only replay (paper Sec. VI-B: K = 400; rotation: 40 Nm/rad):
#: the controller's default, as a 6-vector.
DEFAULT_K = DEFAULT_STIFFNESS_DIAGONAL
#: Recording rate of the oracle's poses [Hz] (paper: demonstrations logged at 100 Hz).
RECORD_HZ = 100.0

FREE = tangent_diagonal(800.0, 60.0)  #: free-space motion stiffness.


@dataclass
class Segment:
    """One stage piece: min-jerk to ``pose`` in ``T`` seconds with stiffness ``K`` (6 diag)."""

    T: float
    pose: np.ndarray
    K: np.ndarray
    label: str = ""
    gripper: float | None = None
    grip_force: float = 70.0
    D: np.ndarray | None = None  #: damping (6 diag); default the controller's rule
    wiggle: tuple[float, float] = (0.0, 0.0)  #: (radius [m], frequency [Hz]) of a lateral circle


@dataclass
class Recording:
    """What the oracle run went through, sampled at :data:`RECORD_HZ`: time, TCP pose (7),
    twist (6), wrench (6), and the gripper commands ``(time, width, force)``."""

    t: list = field(default_factory=list)
    pose: list = field(default_factory=list)
    twist: list = field(default_factory=list)
    wrench: list = field(default_factory=list)
    target: list = field(default_factory=list)
    gripper: list = field(default_factory=list)
    labels: list = field(default_factory=list)
    t_start: float = 0.0

    def arrays(self) -> dict[str, np.ndarray]:
        return {"t": np.array(self.t), "pose": np.array(self.pose),
                "twist": np.array(self.twist), "wrench": np.array(self.wrench),
                "target": np.array(self.target)}


def execute(task: Task, segments: Sequence[Segment], record: Recording | None = None,
            start: np.ndarray | None = None) -> Recording:
    """Run ``segments`` on ``task.world`` with the impedance controller (1 kHz), recording at
    :data:`RECORD_HZ`. The first segment starts at ``start`` (default: the current TCP pose)."""
    w = task.world
    rec = Recording(t_start=w.time) if record is None else record
    prev = w.observe().tcp_pose if start is None else np.asarray(start, float)
    every = max(1, int(round(1.0 / (RECORD_HZ * w.dt))))
    k = 0
    for seg in segments:
        if seg.gripper is not None:
            w.set_gripper(seg.gripper, seg.grip_force)
            rec.gripper.append((w.time, seg.gripper, seg.grip_force))
        p0, p1 = prev[:3], seg.pose[:3]
        q0 = prev[3:]
        dq = quat_log(quat_mul(seg.pose[3:], quat_conj(q0)))
        n = max(1, int(round(seg.T / w.dt)))
        for i in range(1, n + 1):
            s, ds, dds = min_jerk(i / n, 2)
            ds /= seg.T
            dds /= seg.T**2
            pos = p0 + s * (p1 - p0)
            quat = quat_mul(quat_exp(s * dq), q0)
            twist = np.concatenate([ds * (p1 - p0), ds * dq])
            if seg.wiggle[0] > 0:
                # circle of radius amp * sin(pi u), u = normalised time: zero at both ends
                u = i / n
                ph = 2 * math.pi * seg.wiggle[1] * u * seg.T
                env = math.sin(math.pi * u)
                pos = pos + seg.wiggle[0] * env * np.array([math.cos(ph), math.sin(ph), 0.0])
            acc = np.concatenate([dds * (p1 - p0), dds * dq])
            w.command(np.concatenate([pos, quat]), twist, acc, seg.K,
                      None if seg.D is None else np.diag(seg.D))
            w.step()
            if k % every == 0:
                o = w.observe()
                rec.t.append(o.time)
                rec.pose.append(o.tcp_pose)
                rec.twist.append(o.tcp_twist)
                rec.wrench.append(o.wrench)
                rec.target.append(np.concatenate([pos, quat]))
                rec.labels.append(seg.label)
            k += 1
        prev = seg.pose
    return rec


def _fit(segments: list[Segment], T: float) -> list[Segment]:
    """Scale segment durations so that the plan lasts exactly ``T``."""
    total = sum(s.T for s in segments)
    for s in segments:
        s.T *= T / total
    return segments


# ------------------------------------------------------------------------------------------
# Plans per skill (true part poses)
# ------------------------------------------------------------------------------------------
def plan_press_pcb(task, force: float = 28.0) -> list[Segment]:
    """approach, press (site 1), release, transition, press (site 2), retreat; ``force`` [N]
    is the press force commanded through ``x_d = seat - F/K``."""
    yaw = task.fixture_yaw
    Kpress = tangent_diagonal([1500, 1500, 2000], 150)
    F = force  # default 28 N: > 2 x 9.9 N (site 1, pins 1+2), well under 65 N
    tip = P.FINGER_TIP_BELOW_TCP
    segs = []
    for site, first in ((task.site_world(0), True), (task.site_world(1), False)):
        touch = site + [0, 0, tip + P.PCB_TRAVEL]  # TCP when the pads touch the unseated board
        press = site + [0, 0, tip - F / Kpress[2]]  # reference beyond the seat: x_d = seat - F/K
        if first:
            segs.append(Segment(0.9, tcp_down(touch + [0, 0, 0.008], yaw), FREE, "approach"))
        else:
            segs.append(Segment(0.8, tcp_down(touch + [0, 0, 0.008], yaw), Kpress, "transition"))
        segs += [
            Segment(0.3, tcp_down(touch + [0, 0, 0.002], yaw), Kpress, "press"),
            Segment(0.9, tcp_down(press, yaw), Kpress, "press"),
            Segment(0.25, tcp_down(press, yaw), Kpress, "press"),
            Segment(0.4, tcp_down(touch + [0, 0, 0.008 if first else 0.03], yaw),
                    Kpress if first else FREE, "release" if first else "retreat"),
        ]
    return _fit(segs, task.T)


def plan_insert_shaft(task, force: float = 50.0) -> list[Segment]:
    """approach above the gear, descend through it, wiggle into the 1 mm hole, stiff push."""
    top = task.hole_top()
    yaw = task.fixture_yaw
    gear_top = top + [0, 0, 0.001 + P.GEAR_HEIGHT]  # the mounted gear sits 1 mm above the casing
    plunger = task.plunger_top_rest()
    Kpush = tangent_diagonal([1500, 1500, 3000], 100)
    F = force  # default 50 N: > 35 N +- 10 % breakaway of the click
    segs = [
        Segment(1.2, task.tcp_for_tip(gear_top + [0, 0, 0.008], yaw), FREE, "approach"),
        Segment(0.9, task.tcp_for_tip(top + [0, 0, 0.004], yaw),
                tangent_diagonal([600, 600, 800], 60), "approach"),
        Segment(1.6, task.tcp_for_tip(plunger + [0, 0, 0.004], yaw),
                tangent_diagonal([300, 300, 800], 30), "wiggle", wiggle=(0.0004, 3.0)),
        Segment(1.2, task.tcp_for_tip(plunger - [0, 0, P.SHAFT_CLICK_TRAVEL + F / Kpush[2]],
                                      yaw), Kpush, "push"),
        Segment(0.5, task.tcp_for_tip(plunger - [0, 0, P.SHAFT_CLICK_TRAVEL + F / Kpush[2]],
                                      yaw), Kpush, "push"),
    ]
    return _fit(segs, task.T)


def plan_mount_gear(task, force: float = 12.0) -> list[Segment]:
    """approach over the tunnel entry, lower the key in, slide compliantly, light push."""
    floor = P.CASING_TOP - P.TUNNEL_DEPTH
    Kslide = tangent_diagonal([300, 800, 600], 20)  # soft across the tunnel, in yaw: walls steer
    Kpush = tangent_diagonal([300, 800, 1000], 20)
    F = force  # default 12 N: > 6 N +- 10 % latch breakaway, a light push
    g = task.gear_target
    segs = [
        Segment(1.1, task.tcp_for_gear(g(-P.MOUNT_SLIDE, P.CASING_TOP + 0.012)), FREE,
                "approach"),
        Segment(0.8, task.tcp_for_gear(g(-P.MOUNT_SLIDE, floor + 0.0015)),
                tangent_diagonal(600, 40), "approach"),
        Segment(1.5, task.tcp_for_gear(g(0.0, floor + 0.001)), Kslide, "slide"),
        Segment(0.8, task.tcp_for_gear(g(0.0, floor - P.MOUNT_LATCH_TRAVEL - F / Kpush[2])),
                Kpush, "push"),
        Segment(0.6, task.tcp_for_gear(g(0.0, floor - P.MOUNT_LATCH_TRAVEL - F / Kpush[2])),
                Kpush, "push"),
    ]
    return _fit(segs, task.T)


def plan_slide_peg(task, force: float = 10.0, twist: bool = True) -> list[Segment]:
    """attach the peg to the shaft top, slide, twist compliantly to the teeth, push lightly
    (``twist=False`` skips the twist: a physical test of the teeth)."""
    _, ang = task.peg_local()
    yaw0 = task.peg_local_yaw()
    yaw1 = yaw0 - ang if twist else yaw0  # the nearest aligned angle
    Kalign = tangent_diagonal([300, 300, 600], 40)
    Ktwist = tangent_diagonal([300, 300, 600], 15)  # compliant in rotation while twisting
    Kpush = tangent_diagonal([300, 300, 800], 40)
    F = force  # default 10 N: > 5 N +- 10 % washer breakaway, a small force
    pt = task.peg_target
    segs = [
        Segment(0.9, task.tcp_for_peg(pt(SHAFT_TOP + 0.006, yaw0)), FREE, "approach"),
        Segment(0.6, task.tcp_for_peg(pt(SHAFT_TOP - 0.006, yaw0)), Kalign, "attach"),
        Segment(0.9, task.tcp_for_peg(pt(RIB_TOP + 0.002, yaw0)), Kalign, "slide"),
        Segment(0.9, task.tcp_for_peg(pt(RIB_TOP - 0.004, yaw1)), Ktwist, "twist"),
        Segment(1.3, task.tcp_for_peg(pt(WASHER_TOP - P.PEG_LATCH_TRAVEL - F / Kpush[2], yaw1)),
                Kpush, "push"),
        Segment(0.6, task.tcp_for_peg(pt(WASHER_TOP - P.PEG_LATCH_TRAVEL - F / Kpush[2], yaw1)),
                Kpush, "push"),
    ]
    return _fit(segs, task.T)


def plan_pick(task, squeeze: float | None = None) -> list[Segment]:
    """approach (fingers open), descend, close on the part, lift (grasp_gear/pick_*)."""
    g = task.grasp_pose()
    above = np.concatenate([g[:3] + [0, 0, 0.05], g[3:]])
    Kg = tangent_diagonal(1000, 60)
    if squeeze is None:  # ~60 N squeeze (servo 5000 N/m, limit 70 N)
        squeeze = max(task.part_width - 0.012, 0.0)
    segs = [
        Segment(0.45, g, Kg, "approach", gripper=task.start_width),
        Segment(0.30, g, Kg, "grasp", gripper=squeeze),
        Segment(0.45, above, Kg, "lift"),
    ]
    if task.T > 1.5:
        segs.append(Segment(task.T - 1.2, above, Kg, "lift"))
    return _fit(segs, task.T)


PLANNERS: dict[str, Callable[[Task], list[Segment]]] = {
    "press_pcb": plan_press_pcb,
    "insert_shaft": plan_insert_shaft,
    "mount_gear": plan_mount_gear,
    "slide_peg": plan_slide_peg,
    "grasp_gear": plan_pick,
    "pick_shaft": plan_pick,
    "pick_peg": plan_pick,
}


def plan(task: Task, **kwargs) -> list[Segment]:
    """The oracle's segments for ``task`` (computed from its true part poses); ``kwargs`` go to
    the skill's planner (e.g. ``force=``)."""
    try:
        planner = PLANNERS[task.name]
    except KeyError:
        raise ValueError(
            f"no oracle plan for skill {task.name!r}; known: {sorted(PLANNERS)}") from None
    return planner(task, **kwargs)


def run_oracle(task: Task, **kwargs) -> Recording:
    """Execute the oracle plan for the skill's duration ``T`` (the caller settles and checks)."""
    return execute(task, plan(task, **kwargs))


def replay_poses(task: Task, rec: Recording, K: np.ndarray = DEFAULT_K) -> None:
    """Replay the recorded TCP poses (100 Hz, linearly / geodesically interpolated to 1 kHz)
    with finite-difference twists at stiffness ``K`` (default :data:`DEFAULT_K`, critical
    the controller's damping rule), and the recorded gripper commands at their times."""
    w = task.world
    t = np.asarray(rec.t)
    poses = np.asarray(rec.pose)
    if len(t) < 2:
        raise ValueError("replay_poses: the recording has fewer than two samples")
    t_rel = t - t[0]
    vel = np.gradient(poses[:, :3], t_rel, axis=0)
    rot = np.zeros((len(t), 3))
    for i in range(len(t) - 1):
        rot[i] = quat_log(quat_mul(poses[i + 1, 3:], quat_conj(poses[i, 3:]))) / (
            t_rel[i + 1] - t_rel[i])
    rot[-1] = rot[-2]
    grip = [(tg - rec.t_start, width, force) for tg, width, force in rec.gripper]
    play_samples(w, t_rel, poses,
                 lambda j, a: np.concatenate([(1 - a) * vel[j] + a * vel[j + 1], rot[j]]),
                 grip, K)


def play_samples(world, t: np.ndarray, poses: np.ndarray,
                 twist: Callable[[int, float], np.ndarray],
                 gripper: Sequence[tuple[float, float, float]], K: np.ndarray) -> None:
    """Command ``world`` at every control step of ``[0, t[-1]]`` to the poses ``poses`` (n, 7)
    sampled at the times ``t`` (n >= 2, from 0): between two samples the position
    linearly, the orientation along the geodesic (:func:`lfd.manifolds.slerp`); the twist
    ``twist(j, a)`` at fraction ``a`` of the way from sample ``j`` to ``j + 1``; the gripper
    commands ``(time, width, force)`` (in time order) at their times; stiffness ``K``."""
    gi = 0
    n = int(round(t[-1] / world.dt))
    for k in range(n + 1):
        tk = k * world.dt
        while gi < len(gripper) and gripper[gi][0] <= tk + 1e-9:
            world.set_gripper(gripper[gi][1], gripper[gi][2])
            gi += 1
        j = min(max(int(np.searchsorted(t, tk, side="right")) - 1, 0), len(t) - 2)
        a = min(max((tk - t[j]) / (t[j + 1] - t[j]), 0.0), 1.0)
        ref = np.concatenate([(1 - a) * poses[j, :3] + a * poses[j + 1, :3],
                              slerp(poses[j, 3:], poses[j + 1, 3:], a)])
        world.command(ref, twist(j, a), None, K)
        world.step()
