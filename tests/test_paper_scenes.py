"""The Fig. 1 page's values (lfd.paper.scenes.fig1_values) from the scene parameters."""

from __future__ import annotations

from types import SimpleNamespace

import pytest

from lfd.paper import scenes
from lfd.sim.tasks import SKILLS
from lfd.sim.tasks import params as P


def test_fig1_values():
    shots = [SimpleNamespace(force=float(i)) for i in range(len(SKILLS))]
    v = scenes.fig1_values(shots)
    assert v["press_f"] == SKILLS.index("press_pcb")
    assert v["push_f"] == SKILLS.index("insert_shaft")
    assert v["clear_mm"] == pytest.approx(2e3 * (P.HOLE_RADIUS - P.SHAFT_RADIUS))
    assert v["site_mm"] == pytest.approx(1e3 * P.PCB_SITE_TOL)
    assert all(isinstance(x, float) for x in v.values())
