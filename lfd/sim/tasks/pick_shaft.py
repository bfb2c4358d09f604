"""pick_shaft: pick the drive shaft out of the loading rack.

Scene: the shaft stands in a 3 cm deep hole of a rack block (clearance ``RACK_CLEARANCE``),
pose jittered. The fingers grasp it 12 mm below its top and lift it (friction only).
Check: :class:`lfd.sim.tasks.picks.PickTask`.
"""

from __future__ import annotations

from lfd.sim.tasks import params as P
from lfd.sim.tasks.common import DARK, add_box, add_ring, build_shaft_geoms
from lfd.sim.tasks.picks import PickTask

RACK_HEIGHT = 0.04


class PickShaft(PickTask):
    name = "pick_shaft"
    part = "shaft"
    grasp_height = P.SHAFT_LENGTH - 0.012
    part_width = 2 * P.SHAFT_RADIUS
    approach_height = 0.06

    def rest_height(self) -> float:
        return RACK_HEIGHT - P.RACK_HOLE_DEPTH

    def build_holder(self, spec, offset) -> None:
        b = spec.worldbody.add_body()
        b.name = "rack"
        b.pos = [P.LOADING_XY[0] + offset[0], P.LOADING_XY[1] + offset[1], 0.0]
        floor = RACK_HEIGHT - P.RACK_HOLE_DEPTH
        add_box(b, "rack_floor", (0.03, 0.03, 0.5 * floor), (0, 0, 0.5 * floor), rgba=DARK,
                friction=self.mu)
        add_ring(b, "rack_hole", P.SHAFT_RADIUS + P.RACK_CLEARANCE, 0.03, floor, RACK_HEIGHT, 12,
                 rgba=DARK, friction=self.mu)

    def build_part(self, body) -> None:
        build_shaft_geoms(body, self.mu)
