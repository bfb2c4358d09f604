"""The values of the New poses page (lfd.paper.new_poses_page) on a small synthetic summary."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from lfd.paper import new_poses_page as page

SHIFTS, YAWS = [0.0, 0.05, 0.1], [0.0, 15.0, 30.0]


def summary_of(rates: dict, n: int = 10):
    """Summary rows (skill, method, shift, yaw, successes, trials, rate): ``rates[(method,
    axis)]`` lists the rate per level of that axis for the skill "s"."""
    rows = []
    for (method, axis), per_level in rates.items():
        levels = SHIFTS if axis == "shift" else YAWS
        for lv, rate in zip(levels, per_level, strict=True):
            if axis == "yaw" and lv == 0:
                continue  # the unmoved cell once, from the shift axis
            k = round(rate * n)
            rows.append({"skill": "s", "method": method,
                         "shift_m": lv if axis == "shift" else 0.0,
                         "yaw_deg": lv if axis == "yaw" else 0.0,
                         "successes": k, "trials": n, "rate": k / n, "failures": ""})
    return pd.DataFrame(rows)


def curves_of(summary):
    rows = []
    for r in summary.itertuples():
        for axis in ("shift", "yaw"):
            level = r.shift_m if axis == "shift" else r.yaw_deg
            other = r.yaw_deg if axis == "shift" else r.shift_m
            if other == 0:
                rows.append({"skill": r.skill, "method": r.method, "axis": axis, "level": level,
                             "successes": r.successes, "trials": r.trials})
    return pd.DataFrame(rows)


RATES = {("ours", "shift"): [1.0, 0.9, 0.3], ("ours", "yaw"): [1.0, 0.5, 0.2],
         ("replay", "shift"): [0.7, 0.7, 0.7], ("replay", "yaw"): [0.7, 0.8, 0.9]}


def test_holds_up_to_the_threshold():
    s = summary_of(RATES)
    assert page.holds_up_to(s, "s", "ours", "shift", SHIFTS) == 0.05
    assert page.holds_up_to(s, "s", "ours", "yaw", YAWS) == 0.0
    assert page.holds_up_to(s, "s", "replay", "shift", SHIFTS) is None
    assert page.holds_up_to(s, "s", "replay", "shift", SHIFTS, threshold=0.6) == 0.1
    assert page.cell(s, "s", "manual") is None


def test_success_values():
    s = summary_of(RATES)
    trials = pd.DataFrame({"method": ["ours"] * 3, "success": [False, False, True],
                           "shift_m": [0.1, 0.0, 0.1], "yaw_deg": [0.0, 30.0, 0.0],
                           "reason": ["no_click", "no_click", "success"]})
    meta = {"shifts_m": SHIFTS, "yaws_deg": YAWS}
    v = page.success_values(trials, s, curves_of(s), meta, ["s"], ["ours", "replay"])
    assert v["per_skill"].startswith("- **s**: ours 10/10 unmoved, >= 80 % up to 5 cm and only "
                                     "unmoved, 3/10 at 10 cm, 2/10 at 30 deg; replay 7/10")
    assert "never and never" in v["per_skill"]
    assert (v["ours_shift_k"], v["ours_shift_n"]) == (12, 20)
    assert v["ours_shift_pct"] == pytest.approx(60.0)
    assert (v["ours_zero_k"], v["ours_zero_n"]) == (10, 10)
    assert v["ours_moved_fails"] == "`no_click` (2)"
    assert v["best_method"] == "`replay`"  # 0.7 + 0.85 against 0.6 + 0.35


def test_frame_values():
    spread = pd.DataFrame({"range_mm": [3.0, 5.0], "yaw_range_deg": [1.0, 2.0],
                           "w_pos last 3 (mean)": [0.5, 0.6], "w_pos max": [0.7, 0.8]})
    v = page.frame_values(spread)
    assert v["spread_mm_max"] == 5.0 and v["w_last_max"] == 0.6 and v["w_max"] == 0.8
    assert v["d_site_cm"] == pytest.approx(v["site_tol_mm"] / 10 / 0.4)
    assert np.isfinite(v["key_play_mm"])
