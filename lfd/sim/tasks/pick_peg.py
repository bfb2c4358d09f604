"""pick_peg: pick the peg (sleeve) out of its holder ring in the loading area.

Scene: the peg stands on the table inside a 2 cm high holder ring (clearance
``RACK_CLEARANCE``), pose jittered. The fingers grasp it 12 mm below its top and lift it
(friction only). Check: :class:`lfd.sim.tasks.picks.PickTask`.
"""

from __future__ import annotations

from lfd.sim.tasks import params as P
from lfd.sim.tasks.common import DARK, add_ring, build_peg_geoms
from lfd.sim.tasks.picks import PickTask


class PickPeg(PickTask):
    name = "pick_peg"
    part = "peg"
    grasp_height = P.PEG_LENGTH - 0.012
    part_width = 2 * P.PEG_OUTER_RADIUS
    approach_height = 0.06
    frame_names = ("robot", "global")

    def rest_height(self) -> float:
        return 0.0

    def build_holder(self, spec, offset) -> None:
        b = spec.worldbody.add_body()
        b.name = "peg_holder"
        b.pos = [P.LOADING_XY[0] + offset[0], P.LOADING_XY[1] + offset[1], 0.0]
        add_ring(b, "peg_holder_ring", P.PEG_OUTER_RADIUS + P.RACK_CLEARANCE, 0.022, 0.0, 0.02,
                 12, rgba=DARK, friction=self.mu)

    def build_part(self, body) -> None:
        build_peg_geoms(body, self.mu)
