"""press_pcb: press a PCB onto three press-fit pins of the motor base (paper Sec. VI-A).

Scene: the motor base (fixture, jittered pose) with three pins; the PCB (15.6 x 7.5 x 0.2 cm)
rests on the pin tips, 3 mm (``PCB_TRAVEL``) above its seat. The robot presses with its closed
fingers at two sites: between pins 1 and 2, then over pin 3 (stages: approach, press,
transition, press, retreat).

Physics: a 2 mm PCB bends easily over its 3 mm of travel, so the board is modelled as two
rigid segments, one per press site: segment ``a`` over pins 1-2, segment ``b`` over pin 3. Each
is a slide joint (child of the fixture, so board-fixture contacts are filtered) with range
``[0, PCB_TRAVEL]`` and frictionloss = the press-fit breakaway of its pins (``PCB_PIN_FORCE``
each, +-10 % per pin and trial): a segment advances only while the press force on it exceeds the
breakaway (site 1 > ~18 N, site 2 > ~9 N). Pins are drawn but do not collide (the joints are the
press-fits). A press-fit joint with a single DoF was verified free of creep with noslip on; a
3-DoF rigid board with one frictional tendon per pin was not (soft constraints shared the load).

Check (measured at the board): every pin within ``PCB_SEAT_TOL`` of seated; the robot's contact
force on the board (20 ms moving average) never above ``PCB_DAMAGE_FORCE``; every press (contact
force > ``PCB_PRESS_DETECT``; gaps < ``PCB_PRESS_GAP`` merged) within ``PCB_SITE_TOL`` of a press
site, its location being the centre of the contact footprint on the board averaged over the
press, weighted by the force. Reasons: ``board_damaged``, ``pins_not_seated``, ``missed_pin``
(checked in this order: a press that seats all pins but lands off its site is a miss).
"""

from __future__ import annotations

import collections

import mujoco
import numpy as np

from lfd.manifolds import pose_mul, quat_to_matrix
from lfd.sim.tasks import params as P
from lfd.sim.tasks.common import (
    BRASS,
    CYLINDER,
    DARK,
    PCB_RGBA,
    Task,
    add_box,
    add_slider,
    pose_from,
    tcp_down,
)


class PressPCB(Task):
    name = "press_pcb"
    frame_names = ("robot", "global")
    start_width = 0.0

    def build(self, spec: mujoco.MjSpec) -> None:
        r = self.rand
        self.fixture_pose = r.fixture_pose("fixture", P.ASSEMBLY_XY)
        self.pin_force = [r.breakaway(f"pin{i + 1}_force_scale", P.PCB_PIN_FORCE)
                          for i in range(3)]
        fx = spec.worldbody.add_body()
        fx.name = "motor_base"
        fx.pos = list(self.fixture_pose[:3])
        fx.quat = list(self.fixture_pose[3:])
        hx, hy = 0.5 * P.MOTOR_BASE_SIZE[0], 0.5 * P.MOTOR_BASE_SIZE[1]
        add_box(fx, "base_block", (hx, hy, 0.5 * P.PCB_BASE_TOP), (0, 0, 0.5 * P.PCB_BASE_TOP),
                rgba=DARK, friction=self.mu)
        top = P.PCB_BASE_TOP
        seat = top + P.PCB_STANDOFF  # board bottom when seated
        t = P.PCB_SIZE[2]
        for i, (px, py) in enumerate(P.PCB_PINS):
            add_box(fx, f"standoff{i + 1}", (0.004, 0.004, 0.5 * P.PCB_STANDOFF),
                    (px, py, top + 0.5 * P.PCB_STANDOFF), geomtype=CYLINDER, rgba=BRASS,
                    collide=False)
            add_box(fx, f"pin{i + 1}", (0.0012, 0.0012, 0.5 * (P.PCB_STANDOFF + t)),
                    (px, py, top + 0.5 * (P.PCB_STANDOFF + t)), geomtype=CYLINDER,
                    rgba=BRASS, collide=False)
        # The board: two rigid segments (a thin PCB bends by the 3 mm of travel over 15 cm),
        # segment "a" over pins 1-2 and segment "b" over pin 3, each on a slide joint whose
        # frictionloss is the breakaway of its pins. Centres at mid-thickness, PCB_TRAVEL up.
        self.board_seated_z = seat + 0.5 * t
        L, W = P.PCB_SIZE[0], P.PCB_SIZE[1]
        self.segments = (("pcb_a", -0.25 * L, (0, 1)), ("pcb_b", 0.25 * L, (2,)))
        for bname, xc, pins in self.segments:
            b, j = add_slider(fx, bname, (xc, 0.0, self.board_seated_z + P.PCB_TRAVEL),
                              travel=P.PCB_TRAVEL,
                              frictionloss=sum(self.pin_force[k] for k in pins),
                              mass=0.5 * P.PCB_MASS)
            add_box(b, f"{bname}_board", (0.25 * L - 0.0002, 0.5 * W, 0.5 * t), (0, 0, 0),
                    rgba=PCB_RGBA, friction=self.mu, mass=0.5 * P.PCB_MASS)
            for sx, sy in P.PCB_SITES:  # press-site marks (visual)
                if (sx < 0) == (xc < 0):
                    add_box(b, f"{bname}_site", (0.003, 0.003, 0.0002),
                            (sx - xc, sy, 0.5 * t + 0.0002), geomtype=CYLINDER,
                            rgba=(0.9, 0.9, 0.9, 1.0), collide=False)
            for i in range(3):  # chips (visual)
                add_box(b, f"{bname}_chip{i}", (0.007, 0.006, 0.001),
                        (-0.02 + 0.02 * i - xc * 0.25, 0.026 if i != 1 else -0.026,
                         0.5 * t + 0.001), rgba=(0.1, 0.1, 0.1, 1.0), collide=False)

    def closeup(self):
        t = np.array([*self.fixture_pose[:2], P.PCB_BASE_TOP])
        return t, t + np.array([0.30, -0.25, 0.20])

    # -- geometry ---------------------------------------------------------------------------
    def start_pose(self) -> np.ndarray:
        site = self.site_world(0, seated=False)
        return tcp_down(site + [0, 0, 0.06], self.fixture_yaw)

    @property
    def fixture_yaw(self) -> float:
        return float(np.arctan2(*quat_to_matrix(self.fixture_pose[3:])[[1, 0], 0]))

    def site_world(self, i: int, seated: bool = True) -> np.ndarray:
        """World position of press site ``i`` on the board's top face (nominal, flat board)."""
        sx, sy = P.PCB_SITES[i]
        z = self.board_seated_z + 0.5 * P.PCB_SIZE[2] + (0.0 if seated else P.PCB_TRAVEL)
        return pose_mul(self.fixture_pose, pose_from([sx, sy, z]))[:3]

    def _resolve(self) -> None:
        m = self.model
        self.slide_joints = [m.joint(f"{name}_slide").id for name, _, _ in self.segments]
        self._board_mask = np.zeros(m.ngeom, dtype=bool)
        for name, _, _ in self.segments:
            self._board_mask[m.geom(f"{name}_board").id] = True

    def board_pose(self) -> np.ndarray:
        """Pose of the (nominal, unbent) board: fixture pose at the mean segment height."""
        z = self.board_seated_z + P.PCB_TRAVEL - float(np.mean(self.segment_depths()))
        return pose_mul(self.fixture_pose, pose_from([0.0, 0.0, z]))

    def part_poses(self) -> dict[str, np.ndarray]:
        return {"pcb": self.board_pose(), "motor_base": self.fixture_pose.copy(),
                **{f"site{i + 1}": pose_from(self.site_world(i), quat=self.fixture_pose[3:])
                   for i in range(2)}}

    def true_frames(self) -> dict[str, np.ndarray]:
        return {"robot": self.start_tcp.copy(), "global": self.fixture_pose.copy(),
                "object": self.fixture_pose.copy()}

    # -- monitors ---------------------------------------------------------------------------
    def init_monitors(self) -> None:
        n = max(1, int(round(P.PCB_FORCE_WINDOW / self.world.dt)))
        self._window = collections.deque(maxlen=n)
        self._wsum = 0.0
        self.monitor_state = {"peak_force": 0.0, "peak_raw_force": 0.0, "presses": [],
                              "_press": None}

    def monitor(self, world) -> None:
        ms = self.monitor_state
        f, pts, _ = self.contact_force_between(self._board_mask)
        mag = float(np.linalg.norm(f))
        if len(self._window) == self._window.maxlen:
            self._wsum -= self._window[0]
        self._window.append(mag)
        self._wsum += mag
        avg = self._wsum / len(self._window)
        ms["peak_force"] = max(ms["peak_force"], avg)
        ms["peak_raw_force"] = max(ms["peak_raw_force"], mag)
        press = ms["_press"]
        if mag > P.PCB_PRESS_DETECT and len(pts):
            # centre of the contact footprint on the board, in the board frame
            bp = self.fixture_pose
            local = (pts - bp[:3]) @ quat_to_matrix(bp[3:])
            centre = 0.5 * (local[:, :2].min(axis=0) + local[:, :2].max(axis=0))
            if press is None:
                press = ms["_press"] = {"w": 0.0, "c": np.zeros(2), "fmax": 0.0,
                                        "t0": world.time}
            press["w"] += mag
            press["c"] += mag * centre
            press["fmax"] = max(press["fmax"], mag)
            press["t_last"] = world.time
        elif press is not None and world.time - press["t_last"] > P.PCB_PRESS_GAP:
            self._close_press()

    def _close_press(self) -> None:
        ms = self.monitor_state
        press = ms["_press"]
        if press is None:
            return
        c = press["c"] / press["w"]
        d = min(float(np.hypot(*(c - np.array(s)))) for s in P.PCB_SITES)
        ms["presses"].append({"t0": round(press["t0"], 3),
                              "center_mm": (1e3 * c).round(2).tolist(),
                              "site_dist": d, "fmax": round(press["fmax"], 2)})
        ms["_press"] = None

    def segment_depths(self) -> np.ndarray:
        """How far each board segment has been pressed down [m] (0 .. PCB_TRAVEL)."""
        return np.array([self.data.qpos[self.model.jnt_qposadr[j]] for j in self.slide_joints])

    def pin_depths(self) -> np.ndarray:
        """Insertion of pins 1, 2, 3 into the board [m] (PCB_TRAVEL = seated)."""
        a, b = self.segment_depths()
        return np.array([a, a, b])

    def check(self) -> tuple[bool, str, dict]:
        self._close_press()
        ms = self.monitor_state
        depth = self.pin_depths()
        seated = depth >= P.PCB_TRAVEL - P.PCB_SEAT_TOL
        dists = [p["site_dist"] for p in ms["presses"]]
        metrics = {"pin_depth_mm": (1e3 * depth).round(3).tolist(),
                   "peak_force": round(ms["peak_force"], 2),
                   "peak_raw_force": round(ms["peak_raw_force"], 2),
                   "n_presses": len(ms["presses"]),
                   "press_site_dist_mm": [round(1e3 * d, 2) for d in dists]}
        if ms["peak_force"] > P.PCB_DAMAGE_FORCE:
            return False, "board_damaged", metrics
        if not seated.all():
            return False, "pins_not_seated", metrics
        if any(d > P.PCB_SITE_TOL for d in dists):
            return False, "missed_pin", metrics
        return True, "success", metrics
