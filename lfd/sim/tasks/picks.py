"""Shared scene and check of the three pick skills (grasp_gear, pick_shaft, pick_peg)."""

from __future__ import annotations

from abc import abstractmethod

import mujoco
import numpy as np

from lfd.manifolds import pose_mul
from lfd.sim.tasks import params as P
from lfd.sim.tasks.common import R_DOWN, Task, pose_from, quat_yaw


class PickTask(Task):
    """A free part in the loading area, to be grasped by friction with the real fingers.

    Subclasses build the holder (:meth:`build_holder`) and the part (:meth:`build_part`) and give
    the grasp height above the part origin (:attr:`grasp_height`) and width (:attr:`part_width`).
    Check: ``not_grasped`` unless, at the end, the part is ``LIFT_MIN`` above its rest height and
    both finger pads press on it with >= ``HOLD_MIN_FORCE``; ``dropped`` if it was lifted by more
    than ``DROP_HEIGHT`` at some point but is not held at the end.
    """

    part: str = ""
    grasp_height: float = 0.0
    part_width: float = 0.0
    approach_height: float = 0.08
    frame_names = ("robot", "object")

    def build(self, spec: mujoco.MjSpec) -> None:
        r = self.rand
        dx, dy, dyaw = r.pose_jitter("part", P.JITTER_PART_XY, P.JITTER_PART_YAW)
        # the holder's registered (true) pose: the "global" frame of pick_peg (Table I) must see
        # where the holder, and so the part, is
        self.holder_pose = pose_from([P.LOADING_XY[0] + dx, P.LOADING_XY[1] + dy, 0.0])
        self.fixture_pose = self.holder_pose
        self.part_yaw = dyaw
        self.part_rest = pose_from([P.LOADING_XY[0] + dx, P.LOADING_XY[1] + dy,
                                    self.rest_height()], quat=quat_yaw(dyaw))
        self.build_holder(spec, (dx, dy))
        b = spec.worldbody.add_body()
        b.name = self.part
        b.pos = list(self.part_rest[:3])
        b.quat = list(self.part_rest[3:])
        j = b.add_freejoint()
        j.name = f"{self.part}_free"
        self.build_part(b)
        self.start_width = min(self.part_width + 0.024, 0.08)

    @abstractmethod
    def rest_height(self) -> float:
        ...

    @abstractmethod
    def build_holder(self, spec, offset) -> None:
        ...

    @abstractmethod
    def build_part(self, body) -> None:
        ...

    def grasp_pose(self) -> np.ndarray:
        """TCP pose grasping the part at rest (hand axis down, fingers closing across the
        part's y axis), from the part's TRUE rest pose."""
        return pose_mul(self.part_rest, pose_from([0, 0, self.grasp_height], R_DOWN))

    def start_pose(self) -> np.ndarray:
        g = self.grasp_pose()
        return np.concatenate([g[:3] + [0, 0, self.approach_height], g[3:]])

    def _resolve(self) -> None:
        m = self.model
        self._part_mask = np.zeros(m.ngeom, dtype=bool)
        self._part_mask[m.geom_bodyid == m.body(self.part).id] = True
        self._pads = [m.geom("panda_leftfinger_pad").id, m.geom("panda_rightfinger_pad").id]

    def init_monitors(self) -> None:
        self.monitor_state = {"max_lift": 0.0}

    def monitor(self, world) -> None:
        lift = self.body_pose(self.part)[2] - self.part_rest[2]
        if lift > self.monitor_state["max_lift"]:
            self.monitor_state["max_lift"] = float(lift)

    def pad_forces(self) -> list[float]:
        """Normal force of each finger pad on the part [N]."""
        m, d = self.model, self.data
        out = [0.0, 0.0]
        f6 = np.zeros(6)
        for i in range(d.ncon):
            g1, g2 = d.contact.geom[i]
            for k, pad in enumerate(self._pads):
                if (g1 == pad and self._part_mask[g2]) or (g2 == pad and self._part_mask[g1]):
                    mujoco.mj_contactForce(m, d, i, f6)
                    out[k] += float(f6[0])
        return out

    def part_poses(self) -> dict[str, np.ndarray]:
        return {self.part: self.body_pose(self.part), "holder": self.holder_pose.copy()}

    def true_frames(self) -> dict[str, np.ndarray]:
        return {"robot": self.start_tcp.copy(), "object": self.part_rest.copy(),
                "global": self.holder_pose.copy()}

    def closeup(self):
        t = np.array([P.LOADING_XY[0], P.LOADING_XY[1], 0.06])
        return t, t + np.array([0.3, -0.25, 0.15])

    def check(self) -> tuple[bool, str, dict]:
        lift = float(self.body_pose(self.part)[2] - self.part_rest[2])
        pads = self.pad_forces()
        held = min(pads) >= P.HOLD_MIN_FORCE
        metrics = {"lift_mm": round(1e3 * lift, 2),
                   "max_lift_mm": round(1e3 * self.monitor_state["max_lift"], 2),
                   "pad_forces": [round(f, 2) for f in pads]}
        if held and lift >= P.LIFT_MIN:
            return True, "success", metrics
        if self.monitor_state["max_lift"] > P.DROP_HEIGHT and not held:
            return False, "dropped", metrics
        return False, "not_grasped", metrics
