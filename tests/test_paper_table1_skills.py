"""The values of the Table I page (lfd.paper.learning.table1_values, table1_paper_values) on a
small synthetic timing table."""

from __future__ import annotations

import pandas as pd
import pytest

from lfd.paper import learning


def timing(attr, stiff, skills=("a", "b")):
    df = pd.DataFrame({"skill": list(skills), "t_attractor_s": attr, "t_stiffness_s": stiff,
                       "t_total_s": [x + y + 0.1 for x, y in zip(attr, stiff, strict=True)],
                       "paper t(Θ_y) [s]": [10.0, 6.0], "paper t(K*) [s]": [10.0, 2.0],
                       "T [s]": [11.0, 8.0], "paper T [s]": [10.0, 8.0], "M": [4, 2],
                       "paper M": [4, 3], "N": [20, 10], "paper N": [20, 10],
                       "frames": ["r, g", "r, o"], "paper TP": ["r, g", "r, o"]})
    df.attrs.update({"warmup_total_s": {"a": 3.0, "b": 1.0}, "cpu_count": 2})
    return df


def test_table1_values():
    v = learning.table1_values(timing([0.1, 0.3], [0.1, 0.1]))
    assert v["speedup_min"] == pytest.approx(20.0) and v["speedup_max"] == pytest.approx(100.0)
    assert v["share_ours_min"] == pytest.approx(50.0) and v["share_ours_max"] == pytest.approx(75)
    assert v["share_paper_max"] == pytest.approx(75.0)
    assert v["dT_max"] == pytest.approx(10.0) and v["dT_skill"] == "a"
    assert v["max_total_skill"] == "b" and v["max_total"] == pytest.approx(0.5)
    assert v["n_match"] == 1 and v["first_skill"] == "a" and v["warm_first"] == 3.0
    assert v["paper_mean_total"] == pytest.approx(14.0)


def test_table1_paper_values():
    df = timing([0.1, 0.3], [0.1, 0.1])
    dfp = timing([0.05, 0.1], [0.05, 0.1])
    v = learning.table1_paper_values(df, dfp)
    assert v["p_speedup_min"] == pytest.approx(40.0) and v["p_speedup_max"] == pytest.approx(200)
    assert v["p_share_min"] == v["p_share_max"] == pytest.approx(50.0)
    assert v["default_over_paper"] == pytest.approx((0.3 / 0.2 + 0.5 / 0.3) / 2)
