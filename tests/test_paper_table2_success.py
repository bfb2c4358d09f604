"""The values and verdicts of the Table II page (lfd.paper.success.table2_values,
peg_mechanism_text, the deviations tables, the page's provenance and trials) on small synthetic
runs."""

from __future__ import annotations

import math

import pandas as pd
import pytest

from lfd.eval.methods import DEVIATIONS, SHARED_DEVIATIONS
from lfd.paper import success as table2
from lfd.paper.tables import summarize

METRICS = {"peak_force": 30.0, "latch_travel_mm": 1.0, "plunger_travel_mm": 2.0,
           "washer_travel_mm": 3.0}
METHODS = table2.TABLE2_METHODS + table2.SENSITIVITY_METHODS


def default_count(method: str, skill: str) -> int | None:
    """The paper's count for a row it has; pose-stiff as pose; manual N/A where the paper's is."""
    return table2.paper_count("pose" if method == "pose-stiff" else method, skill)


def run_of(successes: dict, reason: str = "not_seated", n: int = 10,
           methods=METHODS, meta: dict | None = None) -> table2.SuccessResults:
    """A Table II run with ``successes[(skill, method)]`` (default: the paper's count)."""
    rows = []
    for skill in table2.TABLE2_SKILLS:
        for method in methods:
            k = successes.get((skill, method), default_count(method, skill))
            for i in range(n):
                ok = k is not None and i < k
                rows.append({"skill": skill, "method": method, "trial": i, "seed": i,
                             "perception": "calibrated", "perception_pos_mm": 0.5 + 0.1 * i,
                             "perception_yaw_deg": 0.2,
                             "success": ok, "reason": "success" if ok else reason,
                             "applicable": k is not None, "error": "",
                             "metrics": {key: val + i for key, val in METRICS.items()}})
    trials = pd.DataFrame(rows)
    return table2.SuccessResults(trials, summarize(trials),
                                 meta or {"trials": n, "seed": table2.TABLE2_SEED,
                                          "seed_drawn": "2026-12-22",
                                          "wall_s": 100.0})


def test_counts_against_the_paper():
    res = run_of({})
    v = table2.table2_values(res, table2.compare_with_paper(res.summary))
    paper_ours = sum(table2.PAPER_TABLE2["ours"].values())
    # both our `paper` and `ours` rows are compared with the paper's one "ours" row
    assert v["ours_total"] == v["paper_total"] == v["paper_ours_total"] == paper_ours
    assert v["base_total"] == v["paper_base_total"]
    assert v["n_consistent"] == v["n_cells"] == 18 and v["diff_cells"] == "none"
    assert "k_manual_press_pcb" not in v and v["k_manual_slide_peg"] == 9
    assert v["k_paper_press_pcb"] == 9 and v["k_pose_stiff_mount_gear"] == 3
    assert v["n_trials"] == 22 * 10 and v["n_row"] == 40
    assert v["f_pcb_ours"] == pytest.approx(34.5)  # median of 30..39
    assert v["ci9_lo"] < 0.9 < v["ci9_hi"] and 0 < v["ci0_hi"] < 0.5
    assert v["k_default"] == 400.0
    assert v["stiff_k_trans"] > v["k_default"] and v["stiff_k_rot"] > 0
    assert v["mount_note"].startswith("every failure of the two is `not_seated`")
    assert v["pcb_base_vs_need"] == ("both below it" if 34.5 < v["pcb_need"] else
                                     "Pose-based above it and Demo-replay above it")
    assert v["replay_peg_verdict"].startswith("consistent with the paper's 2/10")
    assert v["seed"] == table2.TABLE2_SEED and v["seed_drawn"] == "2026-12-22"
    assert v["perception_level"] == "`calibrated`"
    assert v["perception_pos_mm"] == pytest.approx(0.95)
    assert "mean frame error 0.95 mm and 0.20 deg" in v["perception_note"]


def test_differing_cells_and_other_failures():
    res = run_of({("slide_peg", "replay"): 10, ("press_pcb", "ours"): 0}, reason="jammed")
    v = table2.table2_values(res, table2.compare_with_paper(res.summary))
    assert ("Ours (lfd variant) on Press-PCB: 0/10 here, 9/10 in the paper's Ours row"
            in v["diff_cells"])
    assert v["ours_min"] == 0 and v["paper_min"] == 8
    assert v["mount_note"].startswith("their failures are `jammed`")
    assert v["replay_peg_verdict"].startswith("significantly more than the paper's 2/10")
    assert "Press-PCB: paper 9/10, ours 0/10" in v["paper_vs_ours"]
    res = run_of({("mount_gear", "pose"): 10, ("mount_gear", "replay"): 10})
    v = table2.table2_values(res, table2.compare_with_paper(res.summary))
    assert v["mount_note"] == "they do not fail here"


def test_failure_summary_and_ordering():
    res = run_of({("press_pcb", "paper"): 7}, reason="board_damaged")
    f = table2.failure_summary(res.summary)
    assert "Paper (as written): Press-PCB 3/10 (`board_damaged` 3)" in f
    assert "Pose-based: Press-PCB 10/10 (`board_damaged` 10)" in f
    assert "Pose-based at" not in f  # the sensitivity run is not a row of the table
    full = {(s, m): 10 for s in table2.TABLE2_SKILLS for m in METHODS}
    assert table2.failure_summary(run_of(full).summary) == "no row fails"
    # the paper's counts: paper and ours above both baselines on every skill
    assert table2.ordering_note(run_of({}).summary).startswith("on every skill")
    note = table2.ordering_note(run_of({("slide_peg", "replay"): 10}).summary)
    assert note.endswith("not on Slide-Peg") and "Press-PCB, Mount-Gear, Insert-Shaft" in note


def test_sensitivity_run():
    res = run_of({("press_pcb", "pose-stiff"): 4})
    t = table2.sensitivity_table(res.summary)
    assert list(t.index) == ["Pose-based", "Pose-based at ours' free-space stiffness",
                             "Ours (lfd variant)"]
    assert t.loc["Pose-based at ours' free-space stiffness", ("Press-PCB", "successes")] == "4/10"
    assert t.loc["Pose-based", ("Press-PCB", "failures")] == "not_seated 10"
    note = table2.stiffness_note(res.summary)
    assert note.startswith("Press-PCB 4/10 (pose-based 0/10)")
    assert note.endswith("succeeds more often on Press-PCB")
    assert "does not raise" in table2.stiffness_note(run_of({}).summary)
    no_stiff = run_of({}, methods=table2.TABLE2_METHODS)
    assert table2.stiffness_note(no_stiff.summary) == "this run has no `pose-stiff` trials"
    assert "Pose-based at ours' free-space stiffness" not in table2.success_table(
        res.summary).index


def test_build_note_and_page_trials(monkeypatch):
    meta = {"seed": table2.TABLE2_SEED, "provenance": {
        "commit": "0123456789abcdef", "dirty": False, "results_hash": "feedbeef" * 8,
        "seed": table2.TABLE2_SEED, "seed_drawn": "2026-12-22"}}
    note = table2.build_note(meta)
    assert note == ("Computed now, by this build at commit `0123456` (results hash `feedbeef`); "
                    f"base seed {table2.TABLE2_SEED}, drawn 2026-12-22 after the defaults were "
                    "frozen.")
    tuning = table2.build_note({"provenance": {"commit": "", "dirty": True, "seed": 7}})
    assert "a **tuning** seed" in tuning and "no commit" in tuning
    monkeypatch.delenv(table2.TRIALS_ENV, raising=False)
    assert table2.page_trials() == table2.PAPER_TRIALS == 10
    monkeypatch.setenv(table2.TRIALS_ENV, "2")
    assert table2.page_trials() == 2
    for bad in ("0", "ten"):
        monkeypatch.setenv(table2.TRIALS_ENV, bad)
        with pytest.raises(ValueError, match=table2.TRIALS_ENV):
            table2.page_trials()


def test_perception_not_recorded():
    res = run_of({})
    old = res.trials.drop(columns=["perception", "perception_pos_mm", "perception_yaw_deg"])
    v = table2.perception_values(old)
    assert v["perception_level"] == "not recorded" and math.isnan(v["perception_pos_mm"])
    assert "no perception level" in v["perception_note"]


def test_deviations_tables():
    abl = pd.DataFrame([
        {"skill": "press_pcb", "method": m, "success": ok, "applicable": True}
        for m, ks in (("ours", (1, 1)), ("ours-singlepass", (0, 1))) for ok in map(bool, ks)])
    t = table2.deviations_table(abl)
    assert len(t) == len(DEVIATIONS)
    assert list(t.columns) == ["the paper", "ours", "why", "ablation", "ablation vs ours"]
    by = {d.ablation: t.loc[d.option, "ablation vs ours"] for d in DEVIATIONS}
    assert by["ours-singlepass"] == "Press-PCB 1/2 (ours 2/2)"
    for d in DEVIATIONS:
        if d.ablation != "ours-singlepass":
            assert t.loc[d.option, "ablation vs ours"] == "not measured"
    assert (table2.deviations_table(None)["ablation vs ours"] == "not measured").all()
    s = table2.shared_deviations_table()
    assert len(s) == len(SHARED_DEVIATIONS) and "both do" in s.columns
    assert table2.ablations_note(None).startswith("there is no stored ablation sweep")


def test_stored_ablations_are_read():
    abl = table2.load_ablations()
    if abl is None:
        pytest.skip("no stored ablation sweep in this checkout")
    trials, meta = abl
    t = table2.deviations_table(abl)
    measured = [d for d in DEVIATIONS if d.ablation and d.ablation in set(trials["method"])]
    for d in measured:
        assert t.loc[d.option, "ablation vs ours"] != "not measured"
    assert "trials per cell" in table2.ablations_note(abl)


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
