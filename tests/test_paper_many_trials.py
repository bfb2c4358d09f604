"""The values and verdicts of the Many trials page (lfd.paper.success.many_trials_values) on a
small synthetic sweep: counts chosen per cell, summarised as the sweep is; and a sweep stored
before the `paper` and `pose-stiff` rows existed."""

from __future__ import annotations

import math

import pandas as pd
import pytest

from lfd.eval.sweeps import wilson_interval
from lfd.paper import success as table2
from lfd.paper.tables import summarize


def sweep(successes: dict, n: int = 20,
          methods=table2.SWEEP_METHODS) -> table2.SuccessResults:
    """A sweep of ``n`` trials per cell of Table II and the sensitivity run;
    ``successes[(skill, method)]`` successes (default: the paper's rate times n, pose-stiff as
    pose); manual only where the paper has it."""
    rows = []
    for skill in table2.TABLE2_SKILLS:
        for method in methods:
            paper = table2.paper_count("pose" if method == "pose-stiff" else method, skill)
            k = successes.get((skill, method), None if paper is None else paper * n // 10)
            for i in range(n):
                rows.append({"skill": skill, "method": method, "trial": i, "seed": i,
                             "success": k is not None and i < k,
                             "reason": "success" if k is not None and i < k else "no_click",
                             "applicable": k is not None, "error": "", "wall_s": 2.0 + i})
    trials = pd.DataFrame(rows)
    missing = table2.check_cells(trials, allow_missing=True)
    return table2.SuccessResults(trials, summarize(trials),
                                 {"trials": n, "seed": 7, "wall_s": 7200.0, "missing": missing})


def test_counts_and_verdicts():
    res = sweep({("insert_shaft", "ours"): 5, ("slide_peg", "replay"): 20,
                 ("press_pcb", "paper"): 2})
    compare = table2.compare_with_paper(res.summary)
    v = table2.many_trials_values(res, compare)
    assert v["ours_min_skill"] == "Insert-Shaft" and v["ours_min_rate"] == pytest.approx(25)
    assert v["ours_total"] == sum(int(r["successes"]) for _, r in
                                  res.summary[res.summary["method"] == "ours"].iterrows())
    assert v["ours_n"] == 80 and v["n"] == 20 and v["seed"] == 7
    assert v["base_peg"].startswith("Pose-based 2/20") and "Demo-replay 20/20" in v["base_peg"]
    assert v["base_peg"].endswith("above their intervals on the three other skills")
    assert v["n_cells"] == len(compare) == 18  # 5 rows x 4 skills but manual's two N/A
    assert v["n_consistent"] + v["n_higher"] + v["n_lower"] == 18
    assert v["n_lower"] >= 1 and "Ours (lfd variant) on Insert-Shaft (5/20 against" in (
        v["lower_cells"])
    assert "Paper (as written) on Press-PCB (2/20 against the paper's Ours 9/10" in (
        v["lower_cells"])
    assert v["ours_vs_manual"].startswith("Insert-Shaft: ours 5/20, manual")
    assert v["paper_text"].startswith("The paper's method **as written** (`paper`) succeeds in")
    assert "its lowest cell is Press-PCB at 10 %" in v["paper_text"]
    assert v["paper_vs_ours"].startswith("Press-PCB: paper 2/20, ours 18/20")
    assert "Demo-replay: Press-PCB 20/20 (`no_click` 20)" in v["fail_rows"]
    assert v["missing_note"].startswith("The stored sweep has every row")
    assert v["trial_s"] == pytest.approx(11.5) and v["sweep_h"] == pytest.approx(2.0)


def test_a_sweep_without_the_new_rows():
    """A sweep stored before `paper` and `pose-stiff` existed: read as it is, the missing rows
    named, every text still computed from the rows it has."""
    res = sweep({}, methods=("pose", "replay", "ours", "manual"))
    with pytest.raises(ValueError, match="press_pcb/paper"):
        table2.check_cells(res.trials)
    assert table2.check_cells(res.trials, allow_missing=True) == [
        f"{s}/{m}" for s in table2.TABLE2_SKILLS for m in ("paper", "pose-stiff")]
    compare = table2.compare_with_paper(res.summary)
    assert len(compare) == 14 and "paper" not in set(compare["method"])
    v = table2.many_trials_values(res, compare)
    assert v["paper_text"].startswith("This sweep has no `paper` row")
    assert v["paper_vs_ours"].startswith("this sweep has no `paper` row")
    assert v["missing_note"].startswith("**The stored sweep lacks the rows `paper`, "
                                        "`pose-stiff`**")
    assert table2.sweep_command() in v["missing_note"]
    assert math.isnan(v["perception_pos_mm"]) and v["perception_level"] == "not recorded"
    assert list(table2.success_table(res.summary).index) == [
        "Pose-based", "Demo-replay", "Ours (lfd variant)", "Manual"]
    assert table2.sensitivity_table(res.summary).index.tolist() == ["Pose-based",
                                                                    "Ours (lfd variant)"]
    missing = table2.missing_note({"missing": ["slide_peg/paper"]})
    assert missing.startswith("**The stored sweep lacks the rows `paper` (on Slide-Peg)**")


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
    rows = shown.xs("Press-PCB", level="skill")
    assert rows.loc["Paper (as written)", "paper's row"] == "Ours"
    assert rows.loc["Ours (lfd variant)", "paper's row"] == "Ours"
    assert rows.loc["Paper (as written)", "paper"] == rows.loc["Ours (lfd variant)", "paper"]
