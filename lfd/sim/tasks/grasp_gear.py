"""grasp_gear: grasp the spur gear by its hub from the loading area and lift it.

Scene: the gear lies on a pedestal (radius ``PEDESTAL_RADIUS``) in the loading area, its key
hanging beside it; pose jittered (``JITTER_PART_*``). The fingers close on the hub (3.8 cm) and
hold the 0.3 kg gear by friction (no weld). Check: :class:`lfd.sim.tasks.picks.PickTask`.
"""

from __future__ import annotations

from lfd.sim.tasks import params as P
from lfd.sim.tasks.common import ALU, CYLINDER, add_box, build_gear_geoms
from lfd.sim.tasks.picks import PickTask


class GraspGear(PickTask):
    name = "grasp_gear"
    part = "gear"
    grasp_height = 0.0325
    part_width = 2 * P.GEAR_HUB_RADIUS
    approach_height = 0.07

    def rest_height(self) -> float:
        return P.PEDESTAL_HEIGHT

    def build_holder(self, spec, offset) -> None:
        b = spec.worldbody.add_body()
        b.name = "pedestal"
        b.pos = [P.LOADING_XY[0] + offset[0], P.LOADING_XY[1] + offset[1], 0.0]
        add_box(b, "pedestal_geom", (P.PEDESTAL_RADIUS, 0.5 * P.PEDESTAL_HEIGHT),
                (0, 0, 0.5 * P.PEDESTAL_HEIGHT), geomtype=CYLINDER, rgba=ALU, friction=self.mu)

    def build_part(self, body) -> None:
        build_gear_geoms(body, self.mu)
