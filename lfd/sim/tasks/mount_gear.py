"""mount_gear: slide the spur gear along the casing's tunnel and push it lightly into place.

Scene: the rotor casing (fixture, jittered pose) whose top has a tunnel (slot) ``TUNNEL_WIDTH``
wide and ``TUNNEL_DEPTH`` deep along the fixture's y axis at ``x = GEAR_KEY_X``; at its end a
spring latch (the seat). The gear (11.5 x 3.7 cm) starts in the hand, grasped at its hub, with its
metal key 1.5 cm above the tunnel entry (stages: approach, slide in the tunnel, push).

Physics: the gear is a child of the TCP (rigid grasp, downstream of the F/T sensor, known
load). The key (10 x 30 x 12 mm) fits the tunnel with 1.5 mm of play per side, so it jams when
its yaw is off by more than ~4 deg unless the robot is compliant in rotation and lets the walls
steer it. The seat latch is a slide joint with frictionloss ``MOUNT_LATCH_FORCE`` (6 N +-10 %,
a light push) and ``MOUNT_LATCH_TRAVEL`` (3 mm).

Check: ``off_tunnel`` unless the key is inside the tunnel (laterally within its walls and below
the casing top); ``jammed`` unless it reached the tunnel end (``MOUNT_END_TOL``);
``not_seated`` unless the latch moved ``MOUNT_LATCH_CLICK``.
"""

from __future__ import annotations

import mujoco
import numpy as np

from lfd.manifolds import pose_inv, pose_mul, quat_to_matrix
from lfd.sim.tasks import params as P
from lfd.sim.tasks.common import (
    DARK,
    RED,
    Task,
    add_box,
    add_slider,
    build_gear_geoms,
    fixture_body,
    hand_pose_in_tcp,
    pose_from,
)

GRASP_HEIGHT = 0.0325  #: TCP above the gear's disc bottom (pads on the hub, clear of the disc)
TUNNEL_END_Y = 0.5 * P.GEAR_KEY_SIZE[1] + 0.0005  #: end wall of the tunnel (fixture y)


class MountGear(Task):
    name = "mount_gear"
    frame_names = ("robot", "global")
    start_width = 2 * P.GEAR_HUB_RADIUS

    def build(self, spec: mujoco.MjSpec) -> None:
        r = self.rand
        self.fixture_pose = r.fixture_pose("fixture", P.ASSEMBLY_XY)
        self.latch_force = r.breakaway("latch_force_scale", P.MOUNT_LATCH_FORCE)
        fx = fixture_body(spec, "motor_casing", self.fixture_pose)
        mu = self.mu
        hx, hy = 0.5 * P.MOTOR_BASE_SIZE[0], 0.5 * P.MOTOR_BASE_SIZE[1]
        zc = P.CASING_TOP
        x0, x1 = P.GEAR_KEY_X - 0.5 * P.TUNNEL_WIDTH, P.GEAR_KEY_X + 0.5 * P.TUNNEL_WIDTH
        y0, y1 = P.TUNNEL_ENTRY_Y - 0.002, TUNNEL_END_Y
        floor = zc - P.TUNNEL_DEPTH
        low = zc - 0.020

        def box(name, xa, xb, ya, yb, za, zb, rgba=DARK):
            add_box(fx, name, (0.5 * (xb - xa), 0.5 * (yb - ya), 0.5 * (zb - za)),
                    (0.5 * (xa + xb), 0.5 * (ya + yb), 0.5 * (za + zb)), rgba=rgba, friction=mu)

        box("casing_base", -hx, hx, -hy, hy, 0.0, low)
        for layer, za, zb in (("top", floor, zc), ("mid", low, floor)):
            box(f"casing_{layer}_left", -hx, x0, -hy, hy, za, zb)
            box(f"casing_{layer}_right", x1, hx, -hy, hy, za, zb)
            box(f"casing_{layer}_back", x0, x1, y1, hy, za, zb)
        box("casing_top_front", x0, x1, -hy, y0, floor, zc)
        # tunnel floor up to the seat; the seat latch fills the last key length
        seat_y0 = -0.5 * P.GEAR_KEY_SIZE[1] - 0.0005
        box("casing_mid_front", x0, x1, -hy, seat_y0, low, floor, rgba=(0.4, 0.4, 0.42, 1))
        lb, _ = add_slider(fx, "seat_latch", (P.GEAR_KEY_X, 0.5 * (seat_y0 + y1), floor - 0.003),
                           travel=P.MOUNT_LATCH_TRAVEL, frictionloss=self.latch_force,
                           mass=P.MOUNT_LATCH_MASS)
        add_box(lb, "seat_latch_geom", (0.5 * P.TUNNEL_WIDTH - 0.0005,
                                        0.5 * (y1 - seat_y0) - 0.0003, 0.003), (0, 0, 0),
                rgba=RED, friction=mu)
        gx, gy, gyaw = r.pose_jitter("grasp", P.JITTER_GRASP_XY, P.JITTER_GRASP_YAW)
        self.gear_in_tcp = hand_pose_in_tcp(GRASP_HEIGHT, gyaw, gx, gy)
        b = self.hand_attach(spec, "gear", self.gear_in_tcp)
        build_gear_geoms(b, mu)

    @property
    def fixture_yaw(self) -> float:
        R = quat_to_matrix(self.fixture_pose[3:])
        return float(np.arctan2(R[1, 0], R[0, 0]))

    def gear_target(self, y: float, key_bottom: float) -> np.ndarray:
        """World pose of the gear (aligned with the fixture) with its axis at fixture
        ``(0, y)`` and its key's bottom at fixture height ``key_bottom``."""
        return pose_mul(self.fixture_pose,
                        pose_from([0.0, y, key_bottom + P.GEAR_KEY_SIZE[2]]))

    def tcp_for_gear(self, gear_pose: np.ndarray) -> np.ndarray:
        return pose_mul(gear_pose, pose_inv(self.gear_in_tcp))

    def start_pose(self) -> np.ndarray:
        g = self.gear_target(-P.MOUNT_SLIDE, P.CASING_TOP + 0.03)
        return self.tcp_for_gear(g)

    def _resolve(self) -> None:
        self.latch_joint = self.model.joint("seat_latch_slide").id

    def latch_travel(self) -> float:
        return float(self.data.qpos[self.model.jnt_qposadr[self.latch_joint]])

    def part_poses(self) -> dict[str, np.ndarray]:
        return {"gear": self.body_pose("gear"), "casing": self.fixture_pose.copy(),
                "tunnel_entry": self.gear_target(-P.MOUNT_SLIDE, P.CASING_TOP - P.TUNNEL_DEPTH),
                "seat": self.gear_target(0.0, P.CASING_TOP - P.TUNNEL_DEPTH)}

    def true_frames(self) -> dict[str, np.ndarray]:
        return {"robot": self.start_tcp.copy(), "global": self.fixture_pose.copy(),
                "object": self.fixture_pose.copy()}

    def closeup(self):
        t = np.array([*self.fixture_pose[:2], P.CASING_TOP + 0.01])
        return t, t + np.array([0.30, -0.28, 0.18])

    def check(self) -> tuple[bool, str, dict]:
        gear = self.body_pose("gear")
        key = pose_mul(gear, pose_from([P.GEAR_KEY_X, 0.0, -P.GEAR_KEY_SIZE[2]]))
        local = pose_mul(pose_inv(self.fixture_pose), key)
        kx, ky, kz = (float(v) for v in local[:3])
        R = quat_to_matrix(local[3:])
        yaw = float(np.degrees(np.arctan2(R[1, 0], R[0, 0])))
        travel = self.latch_travel()
        metrics = {"key_lateral_mm": round(1e3 * (kx - P.GEAR_KEY_X), 3),
                   "key_from_end_mm": round(1e3 * ky, 3),
                   "key_bottom_below_top_mm": round(1e3 * (P.CASING_TOP - kz), 3),
                   "gear_yaw_deg": round(yaw, 3), "latch_travel_mm": round(1e3 * travel, 3)}
        in_tunnel = abs(kx - P.GEAR_KEY_X) < 0.5 * P.TUNNEL_WIDTH and kz < P.CASING_TOP - 0.002
        if not in_tunnel:
            return False, "off_tunnel", metrics
        if abs(ky) > P.MOUNT_END_TOL:
            return False, "jammed", metrics
        if travel < P.MOUNT_LATCH_CLICK:
            return False, "not_seated", metrics
        return True, "success", metrics
