"""insert_shaft: push the drive shaft through the gear into the casing until it clicks.

Scene: the casing (fixture, jittered pose) with the gear already mounted; below the gear's
opening, a hole of 1 mm diametral clearance (``HOLE_RADIUS``; a 12-gon of boxes with a 3 mm 45
deg chamfer) 4.5 cm deep; at its bottom the click plunger. The shaft (1.6 x 15 cm, a capsule:
chamfered ends) starts in the hand, its tip ~3 cm above the gear (stages: approach, wiggle into
the 1 mm clearance, stiff push).

Physics: the shaft is a child body of the TCP (rigid grasp, downstream of the F/T sensor,
gravity-compensated as a known load). The plunger is a slide joint with frictionloss
``SHAFT_CLICK_FORCE`` (35 N +-10 %, Coulomb breakaway) and ``SHAFT_CLICK_TRAVEL`` (3 mm) of
travel: it moves only while the shaft pushes harder than the breakaway, so a pose-only command
ending at the clicked pose (``K * 3 mm`` ~ 1 N at 400 N/m) leaves it where it is.

Check: ``not_inserted`` unless the tip is inside the hole (radially within ``HOLE_RADIUS``) and
down to the plunger (``SHAFT_DEPTH_TOL``); ``no_click`` unless the plunger moved
``SHAFT_CLICK_DONE``.
"""

from __future__ import annotations

import mujoco
import numpy as np

from lfd.manifolds import pose_inv, pose_mul, quat_to_matrix
from lfd.sim.tasks import params as P
from lfd.sim.tasks.common import (
    Task,
    build_hole,
    build_shaft_geoms,
    build_static_gear,
    fixture_body,
    hand_pose_in_tcp,
    pose_from,
    tcp_down,
)

#: the fingers hold the shaft this far below its top end [m]
GRASP_FROM_TOP = 0.012
GEAR_Z0 = P.CASING_TOP + 0.001  #: the mounted gear's bottom (fixture frame)


class InsertShaft(Task):
    name = "insert_shaft"
    frame_names = ("robot", "global")
    start_width = 2 * P.SHAFT_RADIUS

    def build(self, spec: mujoco.MjSpec) -> None:
        r = self.rand
        self.fixture_pose = r.fixture_pose("fixture", P.ASSEMBLY_XY)
        self.click_force = r.breakaway("click_force_scale", P.SHAFT_CLICK_FORCE)
        fx = fixture_body(spec, "motor_casing", self.fixture_pose)
        build_hole(fx, self.mu, self.click_force)
        build_static_gear(fx, self.mu, GEAR_Z0)
        gx, gy, gyaw = r.pose_jitter("grasp", P.JITTER_GRASP_XY, P.JITTER_GRASP_YAW)
        self.shaft_in_tcp = hand_pose_in_tcp(P.SHAFT_LENGTH - GRASP_FROM_TOP, gyaw, gx, gy)
        b = self.hand_attach(spec, "shaft", self.shaft_in_tcp)
        build_shaft_geoms(b, self.mu)

    @property
    def fixture_yaw(self) -> float:
        R = quat_to_matrix(self.fixture_pose[3:])
        return float(np.arctan2(R[1, 0], R[0, 0]))

    def hole_top(self) -> np.ndarray:
        """World position of the hole's axis at the casing top."""
        return pose_mul(self.fixture_pose, pose_from([0, 0, P.CASING_TOP]))[:3]

    def plunger_top_rest(self) -> np.ndarray:
        return pose_mul(self.fixture_pose, pose_from([0, 0, P.CASING_TOP - P.HOLE_DEPTH]))[:3]

    def tcp_for_tip(self, tip: np.ndarray, yaw: float | None = None) -> np.ndarray:
        """TCP pose that puts the shaft tip at ``tip`` (shaft vertical) with TCP yaw ``yaw``."""
        yaw = self.fixture_yaw if yaw is None else yaw
        tcp = tcp_down([0, 0, 0], yaw)
        shaft = pose_mul(tcp, self.shaft_in_tcp)
        return pose_from(tip - shaft[:3], quat=tcp[3:])

    def start_pose(self) -> np.ndarray:
        top = self.hole_top()
        return self.tcp_for_tip(top + [0, 0, GEAR_Z0 - P.CASING_TOP + P.GEAR_HEIGHT + 0.03])

    def _resolve(self) -> None:
        self.plunger_joint = self.model.joint("plunger_slide").id

    def plunger_travel(self) -> float:
        return float(self.data.qpos[self.model.jnt_qposadr[self.plunger_joint]])

    def part_poses(self) -> dict[str, np.ndarray]:
        return {"shaft": self.body_pose("shaft"), "casing": self.fixture_pose.copy(),
                "hole": pose_from(self.hole_top(), quat=self.fixture_pose[3:])}

    def true_frames(self) -> dict[str, np.ndarray]:
        return {"robot": self.start_tcp.copy(), "global": self.fixture_pose.copy(),
                "object": pose_from(self.hole_top(), quat=self.fixture_pose[3:])}

    def check(self) -> tuple[bool, str, dict]:
        tip = self.body_pose("shaft")[:3]
        local = pose_mul(pose_inv(self.fixture_pose), pose_from(tip))[:3]
        radial = float(np.hypot(local[0], local[1]))
        depth_to_plunger = float(local[2] - (P.CASING_TOP - P.HOLE_DEPTH))
        travel = self.plunger_travel()
        metrics = {"tip_radial_mm": round(1e3 * radial, 3),
                   "tip_above_plunger_mm": round(1e3 * depth_to_plunger, 3),
                   "plunger_travel_mm": round(1e3 * travel, 3),
                   "click_force": round(self.click_force, 2)}
        inserted = radial < P.HOLE_RADIUS and depth_to_plunger < P.SHAFT_DEPTH_TOL
        if not inserted:
            return False, "not_inserted", metrics
        if travel < P.SHAFT_CLICK_DONE:
            return False, "no_click", metrics
        return True, "success", metrics
