"""The values and verdicts of the Many trials page (lfd.paper.success.many_trials_values) on a
small synthetic sweep: counts chosen per cell, summarised as the sweep is."""

from __future__ import annotations

import pandas as pd
import pytest

from lfd.eval.sweeps import wilson_interval
from lfd.paper import success as table2
from lfd.paper.tables import summarize


def sweep(successes: dict, n: int = 20) -> table2.SuccessResults:
    """A sweep of ``n`` trials per cell of Table II; ``successes[(skill, method)]`` successes
    (default: the paper's rate times n); manual only where the paper has it."""
    rows = []
    for skill in table2.TABLE2_SKILLS:
        for method in table2.TABLE2_METHODS:
            paper = table2.PAPER_TABLE2[method][skill]
            k = successes.get((skill, method), None if paper is None else paper * n // 10)
            for i in range(n):
                rows.append({"skill": skill, "method": method, "trial": i, "seed": i,
                             "success": k is not None and i < k,
                             "reason": "success" if k is not None and i < k else "no_click",
                             "applicable": k is not None, "error": "", "wall_s": 2.0 + i})
    trials = pd.DataFrame(rows)
    return table2.SuccessResults(trials, summarize(trials),
                                 {"trials": n, "seed": 7, "wall_s": 7200.0})


def test_counts_and_verdicts():
    res = sweep({("insert_shaft", "ours"): 5, ("slide_peg", "replay"): 20})
    compare = table2.compare_with_paper(res.summary)
    v = table2.many_trials_values(res, compare)
    assert v["ours_min_skill"] == "Insert-Shaft" and v["ours_min_rate"] == pytest.approx(25)
    assert v["ours_total"] == sum(int(r["successes"]) for _, r in
                                  res.summary[res.summary["method"] == "ours"].iterrows())
    assert v["ours_n"] == 80 and v["n"] == 20 and v["seed"] == 7
    assert v["replay_peg"] == pytest.approx(100)
    assert v["n_cells"] == len(compare) == 14
    assert v["n_consistent"] + v["n_higher"] + v["n_lower"] == 14
    assert v["n_lower"] >= 1 and "Ours on Insert-Shaft (5/20 against" in v["lower_cells"]
    assert v["ours_vs_manual"].startswith("Insert-Shaft: ours 5/20, manual")
    assert v["trial_s"] == pytest.approx(11.5) and v["sweep_h"] == pytest.approx(2.0)


def test_interval_widths():
    lo, hi = wilson_interval(9, 10)
    assert table2.wilson_half_width(9, 10) == pytest.approx(50 * (hi - lo))
    v = table2.many_trials_values(sweep({}, n=100), table2.compare_with_paper(sweep({}).summary))
    assert v["halfn"] < v["half10"]
    assert v["higher_cells"] == v["lower_cells"] == "none" or v["n_higher"] + v["n_lower"] > 0


def test_display_of_the_comparison():
    compare = table2.compare_with_paper(sweep({}).summary)
    shown = table2.comparison_display(compare)
    assert list(shown.index.names) == ["skill", "method"]
    assert shown.iloc[0]["lfd"].count("/") == 1 and shown.iloc[0]["paper"].endswith("/10")
