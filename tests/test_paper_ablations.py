"""The values and verdicts of the Ablations page (lfd.paper.ablations_page) on small inputs."""

from __future__ import annotations

import math

import pandas as pd
import pytest

from lfd.paper import ablations_page as page


def comparison(rows):
    """A compare_to_reference-like frame from (skill, method, ours, variant, delta, p) rows."""
    return pd.DataFrame(rows, columns=["skill", "method", "ours", "variant", "delta_rate",
                                       "fisher_p"])


def test_verdict_words_and_significance():
    cmp = comparison([("a", "ours-fixedK", "9/10", "2/10", -0.7, 0.001),
                      ("b", "ours-fixedK", "9/10", "10/10", 0.1, 1.0),
                      ("a", "ours-euclid", "9/10", "9/10", 0.0, 1.0)])
    assert page.verdict(cmp, "ours-fixedK") == (
        "a 2/10 against 9/10 (significantly worse, p = 0.001); "
        "b 10/10 against 9/10 (better, p = 1)")
    assert page.verdict(cmp, "ours-euclid") == "a 9/10 against 9/10 (the same, p = 1)"
    assert page.verdict(cmp, "ours-noprior") == "not run"
    just_above = comparison([("a", "ours-fixedK", "9/10", "5/10", -0.4, page.SIGNIFICANCE)])
    assert "significantly" not in page.verdict(just_above, "ours-fixedK")
    summary = pd.DataFrame({"method": ["ours", "ours-fixedK"], "skill": ["a", "a"],
                            "successes": [9, 2], "trials": [10, 10]})
    v = page.comparison_values(cmp, summary)
    assert set(v) == {"v_fixedK", "v_noprior", "v_paperobj", "v_singlepass", "v_euclid",
                      "v_eq5rot", "v_nocap", "ours_counts"}
    assert v["ours_counts"] == "a 9/10"


def test_press_table_and_values():
    def trial(method, n, dists, ok=True):
        return {"skill": "press_pcb", "method": method, "applicable": True, "success": ok,
                "metrics": {"n_presses": n, "press_site_dist_mm": dists}}

    trials = pd.DataFrame([trial("ours", 2, [0.5, 1.0]), trial("ours", 2, [0.2, 0.4]),
                           trial("ours-fixedK", 3, [0.5, 0.5, 9.0], ok=False),
                           trial("ours-euclid", 2, [2.5, 3.0], ok=False),
                           trial("ours-euclid", 2, [2.2, 1.0], ok=False),
                           trial("ours-M1", 0, [])])
    press = page.press_table(trials)
    assert press.loc["ours", "successes"] == 2
    assert press.loc["ours-fixedK", "trials with a third press"] == 1
    assert math.isnan(press.loc["ours-M1", "worst press off site, max [mm]"])
    v = page.press_values(press)
    assert v["pcb_extra"] == "`ours-fixedK`"
    assert v["pcb_off"] == "`ours-euclid`"  # median worst press 2.75 mm > 2 mm
    assert v["pcb_ours_max"] == pytest.approx(1.0)


def test_learning_and_objective_values():
    fixed = pd.DataFrame({"method": ["ours", "ours", "ours-euclid"],
                          "learn_total_s": [2.0, 4.0, 1.0], "learn_attractor_s": [1.0, 2.0, 0.5]})
    v = page.learning_values(fixed)
    assert v["learn_ours"] == 3.0 and math.isnan(v["learn_fixed"])
    assert v["em_riem"] == 1.5 and v["em_cmp"] == "more" and v["em_paper"].startswith("as")
    choice = {"choice": "wls", "default_objective": "wls", "alpha": 0.05, "reason": "tie",
              "default_successes": 9, "default_trials": 10, "paper_successes": 7,
              "paper_trials": 10}
    v = page.objective_values(choice)
    assert v["obj_agrees"] == "agrees with" and v["obj_wls"] == "9/10"
    assert page.objective_values({**choice, "choice": "paper"})["obj_agrees"].startswith(
        "**does not")
