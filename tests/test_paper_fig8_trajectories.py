"""The values and verdicts of the Fig. 8 page (lfd.paper.execution.fig8_values) on a small
synthetic trial table, through the page's own summary (fig8_summary)."""

from __future__ import annotations

import pandas as pd

from lfd.paper import execution

MEASURES = ("set-point peak acc. [m/s^2]", "set-point tremor [mm/s]", "executed tremor [mm/s]",
            "final offset [mm]", "path length [mm]", "set-point speed dips", "tip_radial_mm",
            "peg_radial_mm", "plunger_travel_mm", "tip_above_plunger_mm")


def trials(outcome, acc=None, xtrem_ours=1.0, seeds=(1, 2)):
    """A fig8_table-like frame: ``outcome[(skill, method)]`` is the failure reason of every
    seed of that cell (None: success); ``acc[method]`` the set-point acceleration."""
    acc = acc or {"replay": 1.0, "manual": 9.0, "ours": 0.5}
    rows = []
    for skill in execution.FIG8_PLANES:
        for m in execution.FIG8_METHODS:
            for seed in seeds:
                reason = outcome.get((skill, m))
                row = {"skill": skill, "method": execution.METHOD_LABELS[m], "seed": seed,
                       "success": reason is None, "reason": reason or "success"}
                row.update({c: 1.0 for c in MEASURES})
                row["set-point peak acc. [m/s^2]"] = acc[m]
                row["set-point tremor [mm/s]"] = 5.0 if m == "replay" else 0.1
                row["executed tremor [mm/s]"] = xtrem_ours if m == "ours" else 1.0
                row["plunger_travel_mm"] = -0.01
                rows.append(row)
    return pd.DataFrame(rows)


def values(table, n=2):
    return execution.fig8_values(table, execution.fig8_summary(table), n)


def test_the_paper_outcomes():
    table = trials({("insert_shaft", "replay"): "no_click"})
    v = values(table)
    assert v["outcomes"].startswith("insert_shaft: demo-replay 0/2 (`no_click x2`)")
    assert v["rep_ins_noclick"] == "did not click the shaft in"
    assert v["acc_top"] == "the manual program, on both skills"
    assert v["trem_top"] == "the replay, on both skills"
    assert (v["ours_ok"], v["man_ok"], v["rep_ok"], v["n_all"]) == (4, 4, 2, 4)
    assert v["match_list"].count(";") == 2  # all three outcomes of the paper
    assert v["xtrem_cmp"] == "about as much as"
    assert v["peg_rep_note"] == "succeeded"
    assert v["ins_travel"] == "demo-replay 0.0, manual 0.0, ours 0.0"  # no "-0.0"
    assert v["insert_shaft_ours_acc"] == 0.5


def test_other_outcomes():
    table = trials({("slide_peg", "replay"): "teeth_not_aligned",
                    ("insert_shaft", "ours"): "no_click"},
                   acc={"replay": 1.0, "manual": 0.1, "ours": 0.5},
                   xtrem_ours=1.0 + 2 * execution.TREMOR_SAME_BAND)
    v = values(table)
    assert v["acc_top"] == "demo-replay on insert_shaft; demo-replay on slide_peg"
    assert v["match_list"] == (
        "the manual programs are reliable, with a piecewise-linear, cornered motion")
    assert v["xtrem_cmp"] == "more than"
    assert v["peg_rep_note"] == "succeeded 0 times of 2"
    assert v["rep_ins_noclick"] == "ended with `success`"


def test_one_decimal():
    assert execution.one_decimal(-0.04) == "0.0" and execution.one_decimal(1.26) == "1.3"
