"""The values and verdicts of the Table II page (lfd.paper.success.table2_values,
peg_mechanism_text) on a small synthetic run."""

from __future__ import annotations

import pandas as pd
import pytest

from lfd.paper import success as table2
from lfd.paper.tables import summarize

METRICS = {"peak_force": 30.0, "latch_travel_mm": 1.0, "plunger_travel_mm": 2.0,
           "washer_travel_mm": 3.0}


def run_of(successes: dict, reason: str = "not_seated", n: int = 10) -> table2.SuccessResults:
    """A Table II run with ``successes[(skill, method)]`` (default: the paper's count)."""
    rows = []
    for skill in table2.TABLE2_SKILLS:
        for method in table2.TABLE2_METHODS:
            k = successes.get((skill, method), table2.PAPER_TABLE2[method][skill])
            for i in range(n):
                ok = k is not None and i < k
                rows.append({"skill": skill, "method": method, "trial": i, "seed": i,
                             "success": ok, "reason": "success" if ok else reason,
                             "applicable": k is not None, "error": "",
                             "metrics": {key: val + i for key, val in METRICS.items()}})
    trials = pd.DataFrame(rows)
    return table2.SuccessResults(trials, summarize(trials),
                                 {"trials": n, "seed": 2021, "wall_s": 100.0})


def test_counts_against_the_paper():
    res = run_of({})
    v = table2.table2_values(res, table2.compare_with_paper(res.summary))
    assert v["ours_total"] == v["paper_ours_total"] == sum(table2.PAPER_TABLE2["ours"].values())
    assert v["base_total"] == v["paper_base_total"]
    assert v["n_consistent"] == v["n_cells"] == 14 and v["diff_cells"] == "none"
    assert "k_manual_press_pcb" not in v and v["k_manual_slide_peg"] == 9
    assert v["n_trials"] == 14 * 10 and v["n_ours"] == 40
    assert v["f_pcb_ours"] == pytest.approx(34.5)  # median of 30..39
    assert v["ci9_lo"] < 0.9 < v["ci9_hi"] and 0 < v["ci0_hi"] < 0.5
    assert v["k_default"] == 400.0
    assert v["mount_note"].startswith("every failure of the two is `not_seated`")


def test_differing_cells_and_other_failures():
    res = run_of({("slide_peg", "replay"): 10, ("press_pcb", "ours"): 0}, reason="jammed")
    v = table2.table2_values(res, table2.compare_with_paper(res.summary))
    assert "Ours on Press-PCB: 0/10 here, 9/10 in the paper" in v["diff_cells"]
    assert v["ours_min"] == 0
    assert v["mount_note"].startswith("their failures are `jammed`")
    res = run_of({("mount_gear", "pose"): 10, ("mount_gear", "replay"): 10})
    v = table2.table2_values(res, table2.compare_with_paper(res.summary))
    assert v["mount_note"] == "they do not fail here"


def test_peg_mechanism_text():
    assert table2.peg_mechanism_text(None, None) == "no replay of Slide-Peg succeeded in this run"
    pc = {"force": 7.2, "t": 1.234, "v": -0.05, "beyond_mm": 1.25}
    text = table2.peg_mechanism_text(3, pc)
    assert text.startswith("in the first successful replay (scene seed 3) the contact force "
                           "peaks at 7 N, 1.23 s into the replay, while the TCP moves at 50 mm/s")
    assert "*beyond* its set-point" in text
    assert "the spring does push" in table2.peg_mechanism_text(3, {**pc, "beyond_mm": -0.5})
    trials = run_of({("slide_peg", "replay"): 0}).trials
    assert table2.peg_mechanism(trials) == {"peg_mech": "no replay of Slide-Peg succeeded in "
                                                        "this run"}
