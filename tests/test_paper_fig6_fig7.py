"""The values of the Fig. 6 and Fig. 7 pages (lfd.paper.adaptation.fig6_values, fig7_values) on
small synthetic runs and tables."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pandas as pd
import pytest

from lfd.paper import adaptation

NUM_KEYS = ("t", "d_y", "d_y_s", "x_minus_y_mm", "ref_minus_y_mm", "ref_minus_x_mm",
            "horizon_steps", "changed_fraction", "transitions", "transition_first",
            "transition_last", "replans", "replan_median_ms", "replan_p90_ms", "replan_max_ms",
            "snapshot_ms", "push_start", "push_end", "component")


def fake_run(success=True, reason="success", d_y=(0, 0, 3), replan_ms=(5.0, 0.5, 2.0, 0.4),
             obs_x=(0.0, 0.01, 0.002)):
    n = len(obs_x)
    samples = {"observation": np.column_stack([obs_x, np.zeros(n)]),
               "ref_pose": np.zeros((n, 2))}
    trace = SimpleNamespace(replans={"d_y": np.array(d_y), "replan_ms": np.array(replan_ms)},
                            samples=samples)
    return SimpleNamespace(success=success, reason=reason, seed=61, trace=trace)


def test_fig6_values():
    num = {k: 0.5 for k in NUM_KEYS} | {"component": 2, "d_y_s": 1.0, "changed_fraction": 0.25}
    v = adaptation.fig6_values(fake_run(), fake_run(False, "no_click", d_y=(0, 0, 0)),
                               fake_run(d_y=(1, 2, 0), obs_x=(0.0, 0.001, 0.0)), num)
    assert v["f6_comp"] == 3 and v["f6_changed_pct"] == 25.0
    assert v["f6_dy_capped"] == "the cap `max_transition`"
    assert v["f6_over1"] == pytest.approx(100 / 3)  # 0.5, 2.0, 0.4 ms after the first re-plan
    assert v["f6_success"] == "succeeds" and v["f6_default_success"] == "fails (no_click)"
    assert v["f6_default_transitions"] == 0 and v["f6_sensed_transitions"] == 2
    assert v["f6_obs_mm"] == pytest.approx(10.0) and v["f6_sensed_obs_mm"] == pytest.approx(1.0)
    below = adaptation.fig6_values(fake_run(), fake_run(), fake_run(), {**num, "d_y_s": 0.4})
    assert below["f6_dy_capped"] == "below the cap `max_transition`"


def test_fig7_values():
    idx = pd.MultiIndex.from_tuples([("ours", "fig7"), ("ours", "force-z-down-push"),
                                     ("ours", "none"), ("pose", "fig7")])
    table = pd.DataFrame({"max |x - y*| along x [mm]": [5.0, 1.0, 0.0, 7.0],
                          "recovery [s]": [0.2, 0.0, 0.0, 0.3], "y* moved [mm]": [0.1, 0, 0, 0],
                          "applied z [N]": [10.0, 0, 0, 10.0],
                          "part force change [N]": [-8.0, 4.0, 0.0, 0.0],
                          "steady push [N]": [33.0, 30.0, 31.0, 0.5],
                          "success": [True, False, True, False],
                          "reason": ["success", "no_click", "success", "no_click"],
                          "transitions": [0, 0, 1, 0]}, index=idx)
    v = adaptation.fig7_values(table, np.array([28.0, 32.0]), seed=71)
    assert v["f7_lift_share"] == pytest.approx(80.0)
    assert v["f7_steady_rel"] == pytest.approx(10.0)
    assert v["f7_ours"] == "succeeds" and v["f7_down"] == "fails"
    assert v["f7_pose"] == "fails (no_click)"
    assert (v["f7_ours_ok"], v["f7_ours_n"], v["f7_pose_ok"], v["f7_pose_n"]) == (2, 3, 0, 1)
    assert v["f7_transitions"] == 1 and v["f7_none_steady"] == 31.0 and v["f7_seed"] == 71
