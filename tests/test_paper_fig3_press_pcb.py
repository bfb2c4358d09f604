"""The verdicts of the Fig. 3 page (lfd.paper.execution.fig3_press_values) on small tables."""

from __future__ import annotations

import pandas as pd
import pytest

from lfd.paper import execution
from lfd.paper.glue import Md, signed_percent, span


def press_table(rows):
    """A table shaped like lfd.paper.execution.press_table from (source, press, t0, duration,
    peak, median) rows (heights and breakaways filled in)."""
    cols = ["t0 [s]", "duration [s]", "peak f_z [N]", "median f_z [N]"]
    frame = pd.DataFrame([dict(zip(["source", "press", *cols], r, strict=True)) for r in rows])
    frame["needed [N]"] = 20.0
    frame["fingertip min [mm]"] = 0.5
    frame["attractor min [mm]"] = -40.0
    frame["attractor below pose [mm]"] = 30.0
    return frame.set_index(["source", "press"])


DEMOS = [("demo 0", 1, 1.0, 1.0, 40.0, 30.0), ("demo 0", 2, 3.0, 1.0, 42.0, 30.0)]


def test_span_and_percent():
    assert span(1.2, 1.4) == "1" and span(1.0, 3.0, unit=" N") == "1 to 3 N"
    assert signed_percent(0.123) == "+12 %" and signed_percent(-0.004) == "0 %"
    assert isinstance(span(1, 2), Md)


@pytest.mark.parametrize("median, match", [(30.0 * (1 + 0.9 * execution.FORCE_MATCH_TOL), True),
                                           (30.0 * (1 - 0.9 * execution.FORCE_MATCH_TOL), True),
                                           (30.0 * (1 + 1.1 * execution.FORCE_MATCH_TOL), False)])
def test_force_match_uses_the_tolerance(median, match):
    table = press_table(DEMOS + [("seed 1", 1, 1.5, 1.0, 40.0, median),
                                 ("seed 1", 2, 3.5, 1.0, 40.0, median)])
    v = execution.fig3_press_values(table, n_ok=1, n_seeds=1)
    assert ("does **not**" not in v["force_match"]) == match
    assert v["n_long"] == 2


def test_short_contacts_are_not_presses():
    short = 0.5 * execution.LONG_PRESS_S
    table = press_table(DEMOS + [("seed 1", 1, 1.5, 1.0, 40.0, 30.0),
                                 ("seed 1", 2, 2.5, short, 12.0, 8.0),
                                 ("seed 1", 3, 3.5, 1.0, 40.0, 30.0)])
    v = execution.fig3_press_values(table, n_ok=1, n_seeds=1)
    assert v["n_long"] == 2
    assert v["x_med"] == "30" and v["med_ratio"] == "0 %"
    assert v["short_note"].startswith("1 further short contact(s)")
    assert f"{short * 1e3:.0f} ms and 12 N" in v["short_note"]


def test_onset_impact_and_the_check():
    peak = 40.0 * execution.ONSET_IMPACT_RATIO + 1.0
    table = press_table(DEMOS + [("seed 1", 1, 1.5, 1.0, peak, 30.0),
                                 ("seed 2", 1, 1.5, 1.0, peak + 2.0, 30.0)])
    v = execution.fig3_press_values(table, n_ok=1, n_seeds=2)
    assert v["x_peak1"] == pytest.approx(peak + 1.0)
    assert v["onset_note"].startswith("(the fingers arrive")
    assert v["check_match"].startswith("1 of the 2 executions failed")
    assert v["short_note"] == "no other contact with the board"
    v = execution.fig3_press_values(press_table(DEMOS + [("seed 1", 1, 1.5, 1.0, 40.0, 30.0)]),
                                    n_ok=1, n_seeds=1)
    assert v["onset_note"] == "(no larger impact than the teacher's)"
    assert v["check_match"].startswith("every execution seated the pins")
