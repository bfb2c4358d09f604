"""slide_peg: slide the peg over the inserted shaft, twist to match the teeth, push down lightly.

Scene: the casing (fixture, jittered pose) with the gear mounted and the shaft inserted (both
fixtures now). Below the top 4 cm of the shaft (the smooth slide section) run 4 ribs (the
shaft's inline teeth) at a random angle per trial; at the gear's bore bottom a retaining washer
(latch). The peg (a 2.4 x 10.2 cm sleeve with 4 inward keys at its bottom) starts in the hand
8 mm above the shaft top, its keys misaligned with the ribs (stages: attach, slide, twist,
push).

Physics: the peg is a child of the TCP (rigid grasp, downstream of the F/T sensor, known load).
Its keys hug the shaft core with 0.4 mm of radial play (attach within 1 mm) and pass the ribs
only when the peg's angle matches the ribs' gaps within ``PEG_TEETH_TOL`` (+-5 deg, from the
key/rib geometry). The rib tops and the key bottoms are chamfered (``PEG_RIB_ROOF``,
``PEG_KEY_ROOF``: pointed 45 deg roofs, as spline ends are chamfered to ease assembly; MuJoCo
has no wedge, so each roof is a square bar turned 45 deg about the radial axis, half of it
inside the straight rib or key). A key that lands on a rib meets it flank on flank: pushed down
lightly, a peg that is free to turn about its axis slides into the nearest gap (any start
within +-45 deg of a gap), while a peg held at its angle by a rotationally stiff command stands
on the flanks. The chamfers' torque under a 10 N push is small (~0.02 Nm: friction up to 0.65
leaves ~0.2 of the push tangential on 45 deg flanks, at the keys' 9.5 mm radius), so only a
rotational stiffness of ~0.1 Nm/rad or less about the axis lets them turn the peg by tens of
degrees. The washer is a slide joint with frictionloss ``PEG_LATCH_FORCE`` (5 N +-10 %, a
small push) and ``PEG_LATCH_TRAVEL``.

Frames: the ``object`` frame is the shaft's top with the fixture's orientation
(:meth:`SlidePeg.shaft_top_pose`): what a camera measures of a round shaft. The teeth angle is
in no frame (the teeth are small and hidden by the peg itself), so no method is told it; the
scene's truth (:meth:`SlidePeg.teeth_pose`, ``teeth_angle``) is for the oracle and the check.

Check: ``not_attached`` unless the peg's bottom is around the shaft (axis within
``PEG_ATTACH_TOL``, below the shaft top); ``teeth_not_aligned`` unless the keys went past the
rib tops (key tips ``PEG_ENGAGED_BELOW`` below the ridges: past both roofs, between the ribs);
``not_pushed_down`` unless the washer moved ``PEG_LATCH_CLICK``.
"""

from __future__ import annotations

import math

import mujoco
import numpy as np

from lfd.manifolds import pose_inv, pose_mul, quat_to_matrix
from lfd.sim.tasks import params as P
from lfd.sim.tasks.common import (
    BRASS,
    STEEL,
    Task,
    add_box,
    add_chamfered_rib,
    add_ring,
    add_slider,
    build_casing_block,
    build_peg_geoms,
    build_static_gear,
    fixture_body,
    hand_pose_in_tcp,
    pose_from,
    quat_yaw,
)

GRASP_FROM_TOP = 0.012  #: the fingers hold the peg this far below its top [m]
GEAR_Z0 = P.CASING_TOP + 0.001
SHAFT_TIP = P.CASING_TOP - P.HOLE_DEPTH - P.SHAFT_CLICK_TRAVEL  #: inserted, clicked shaft
SHAFT_TOP = SHAFT_TIP + P.SHAFT_LENGTH
RIB_TOP = P.CASING_TOP + P.PEG_RIB_TOP
WASHER_TOP = P.CASING_TOP + P.PEG_LATCH_TOP


def wrap_quarter(a: float) -> float:
    """Angle wrapped to [-45 deg, 45 deg) (the teeth repeat every 90 deg)."""
    q = math.pi / 2
    return (a + q / 2) % q - q / 2


class SlidePeg(Task):
    name = "slide_peg"
    frame_names = ("robot", "object")
    start_width = 2 * P.PEG_OUTER_RADIUS

    def build(self, spec: mujoco.MjSpec) -> None:
        r = self.rand
        self.fixture_pose = r.fixture_pose("fixture", P.ASSEMBLY_XY)
        self.teeth_angle = r.sym("teeth_angle", P.PEG_TEETH_ANGLE_RANGE)
        self.latch_force = r.breakaway("latch_force_scale", P.PEG_LATCH_FORCE)
        mu = self.mu
        fx = fixture_body(spec, "motor_casing", self.fixture_pose)
        build_casing_block(fx, mu, column_top=P.CASING_TOP)
        build_static_gear(fx, mu, GEAR_Z0)
        rs = P.SHAFT_RADIUS
        add_box(fx, "shaft_geom", (rs, 0.5 * P.SHAFT_LENGTH - rs),
                (0, 0, SHAFT_TIP + 0.5 * P.SHAFT_LENGTH), geomtype=mujoco.mjtGeom.mjGEOM_CAPSULE,
                rgba=STEEL, friction=mu)
        for k in range(P.PEG_N_KEYS):
            a = self.teeth_angle + math.pi / 4 + k * math.pi / 2
            add_chamfered_rib(fx, f"shaft_rib{k}", a, WASHER_TOP + 0.001, RIB_TOP, mu)
        wb, _ = add_slider(fx, "washer", (0, 0, WASHER_TOP - 0.001), travel=P.PEG_LATCH_TRAVEL,
                           frictionloss=self.latch_force, mass=P.PEG_LATCH_MASS)
        add_ring(wb, "washer_geom", 0.0086, 0.0124, -0.001, 0.001, 8, rgba=BRASS, friction=mu)
        gx, gy, gyaw = r.pose_jitter("grasp", P.JITTER_GRASP_XY, P.JITTER_GRASP_YAW)
        self.peg_in_tcp = hand_pose_in_tcp(P.PEG_LENGTH - GRASP_FROM_TOP, gyaw, gx, gy)
        b = self.hand_attach(spec, "peg", self.peg_in_tcp)
        build_peg_geoms(b, mu)

    @property
    def fixture_yaw(self) -> float:
        R = quat_to_matrix(self.fixture_pose[3:])
        return float(np.arctan2(R[1, 0], R[0, 0]))

    def shaft_top_pose(self) -> np.ndarray:
        """Pose of the shaft's top with the fixture's orientation (the object frame).

        What a camera measures of a round shaft: its axis and top. The ribs' angle is not in
        it (a 1.6 cm shaft's teeth seen from above the peg are hidden by the peg itself, and
        the skill does not need it: the chamfers and a compliant twist find the gaps)."""
        return pose_mul(self.fixture_pose, pose_from([0, 0, SHAFT_TOP]))

    def teeth_pose(self) -> np.ndarray:
        """The shaft's top with x along the middle of a tooth gap: the scene's truth, for the
        oracle and the check only (no method is given it)."""
        return pose_mul(self.fixture_pose, pose_from([0, 0, SHAFT_TOP],
                                                     quat=quat_yaw(self.teeth_angle)))

    def peg_target(self, bottom_z: float, yaw: float) -> np.ndarray:
        """World pose of the peg with its bottom on the shaft axis at fixture height
        ``bottom_z`` and its keys at angle ``yaw`` relative to the fixture."""
        return pose_mul(self.fixture_pose, pose_from([0, 0, bottom_z], quat=quat_yaw(yaw)))

    def tcp_for_peg(self, peg_pose: np.ndarray) -> np.ndarray:
        return pose_mul(peg_pose, pose_inv(self.peg_in_tcp))

    def start_pose(self) -> np.ndarray:
        return self.tcp_for_peg(self.peg_target(SHAFT_TOP + 0.02, 0.0))

    def _resolve(self) -> None:
        self.washer_joint = self.model.joint("washer_slide").id

    def washer_travel(self) -> float:
        return float(self.data.qpos[self.model.jnt_qposadr[self.washer_joint]])

    def peg_local(self) -> tuple[np.ndarray, float]:
        """Peg bottom position in the fixture frame and its key angle relative to the gaps."""
        local = pose_mul(pose_inv(self.fixture_pose), self.body_pose("peg"))
        R = quat_to_matrix(local[3:])
        yaw = math.atan2(R[1, 0], R[0, 0])
        return local[:3], wrap_quarter(yaw - self.teeth_angle)

    def peg_local_yaw(self) -> float:
        """Angle of the peg about its axis relative to the fixture [rad]."""
        local = pose_mul(pose_inv(self.fixture_pose), self.body_pose("peg"))
        R = quat_to_matrix(local[3:])
        return math.atan2(R[1, 0], R[0, 0])

    def part_poses(self) -> dict[str, np.ndarray]:
        return {"peg": self.body_pose("peg"), "casing": self.fixture_pose.copy(),
                "shaft_top": self.shaft_top_pose()}

    def true_frames(self) -> dict[str, np.ndarray]:
        return {"robot": self.start_tcp.copy(), "object": self.shaft_top_pose(),
                "global": self.fixture_pose.copy()}

    def closeup(self):
        t = np.array([*self.fixture_pose[:2], P.CASING_TOP + 0.06])
        return t, t + np.array([0.26, -0.2, 0.12])

    def check(self) -> tuple[bool, str, dict]:
        pos, ang = self.peg_local()
        radial = float(np.hypot(pos[0], pos[1]))
        travel = self.washer_travel()
        metrics = {"peg_radial_mm": round(1e3 * radial, 3),
                   "peg_bottom_above_washer_mm": round(1e3 * float(pos[2] - WASHER_TOP), 3),
                   "teeth_angle_error_deg": round(math.degrees(ang), 3),
                   "washer_travel_mm": round(1e3 * travel, 3)}
        if radial > P.PEG_ATTACH_TOL or pos[2] > SHAFT_TOP:
            return False, "not_attached", metrics
        if pos[2] > RIB_TOP - P.PEG_ENGAGED_BELOW:
            return False, "teeth_not_aligned", metrics
        if travel < P.PEG_LATCH_CLICK:
            return False, "not_pushed_down", metrics
        return True, "success", metrics
