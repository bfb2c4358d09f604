"""The Robot model page's module (lfd.paper.robot_model) on synthetic sweeps: the tables, the
glued values, the figures and the errors for missing or mislabelled sweeps."""

from __future__ import annotations

import json

import matplotlib
import pandas as pd
import pytest

from lfd.paper import robot_model as RM

matplotlib.use("Agg")

SKILLS = ("press_pcb", "slide_peg")


def _rows(level: str, method: str, successes: dict[str, int], n: int = 4) -> list[dict]:
    rows = []
    for skill in SKILLS:
        for i in range(n):
            ok = i < successes[skill]
            rows.append({"skill": skill, "method": method, "trial": i, "seed": 100 + i,
                         "perception": "calibrated", "perception_pos_mm": 0.4,
                         "perception_yaw_deg": 0.2, "plant": level, "success": ok,
                         "reason": "success" if ok else "missed_pin", "metrics": "{}",
                         "applicable": True, "error": "", "wall_s": 1.0})
    return rows


def _write(d, name: str, rows: list[dict]) -> None:
    pd.DataFrame(rows).to_csv(d / f"{name}.csv", index=False)
    (d / f"{name}.json").write_text(json.dumps({"name": name, "trials": 4, "params": {}}))


@pytest.fixture()
def sweeps(tmp_path):
    _write(tmp_path, "plant_ideal", _rows("ideal", "ours", {"press_pcb": 4, "slide_peg": 4})
           + _rows("ideal", "pose", {"press_pcb": 0, "slide_peg": 1}))
    _write(tmp_path, "robustness_calibrated",
           _rows("identified", "ours", {"press_pcb": 4, "slide_peg": 3})
           + _rows("identified", "pose", {"press_pcb": 0, "slide_peg": 0}))
    _write(tmp_path, "plant_identified2x",
           _rows("identified2x", "ours", {"press_pcb": 2, "slide_peg": 3})
           + _rows("identified2x", "pose", {"press_pcb": 0, "slide_peg": 0}))
    _write(tmp_path, "plant_candidates",
           _rows("identified", "ours-nowrench", {"press_pcb": 0, "slide_peg": 3})
           + _rows("identified", "ours-track", {"press_pcb": 1, "slide_peg": 2}))
    return tmp_path


def test_load_and_tables(sweeps):
    res = RM.load_plant(sweeps)
    assert list(dict.fromkeys(res.trials["level"])) == ["ideal", "identified", "identified2x"]
    summary = RM.summary_by_plant(res.trials)
    assert len(summary) == 3 * 2 * 2
    cand = RM.candidates_summary(res)
    # ours at the identified plant comes from the identified sweep, the candidates after it
    assert list(dict.fromkeys(cand["method"])) == ["ours", "ours-nowrench", "ours-track"]
    table = RM.candidates_table(cand)
    assert table.loc[RM.CANDIDATE_LABELS["ours"], "Press-PCB"].startswith("4/4 [")
    assert "missed_pin 4" in table.loc[RM.CANDIDATE_LABELS["ours-nowrench"], "Press-PCB"]
    v = RM.robot_model_values(res, summary, cand)
    assert (v["ours_identified_k"], v["ours_identified_n"]) == (7, 8)
    assert (v["nowrench_k"], v["nowrench_n"]) == (3, 8)
    assert "`identified2x`: Press-PCB 2/4, Slide-Peg 3/4" in v["ours_by_level"]
    assert v["n_trials"] == 4
    RM.plot_success(summary)


def test_a_missing_or_mislabelled_sweep_is_named(sweeps):
    (sweeps / "plant_candidates.csv").unlink()
    with pytest.raises(FileNotFoundError, match="plant_candidates"):
        RM.load_plant(sweeps)
    _write(sweeps, "plant_candidates", _rows("identified", "ours-track",
                                              {"press_pcb": 1, "slide_peg": 2}))
    _write(sweeps, "plant_ideal", _rows("identified", "ours", {"press_pcb": 4, "slide_peg": 4}))
    with pytest.raises(ValueError, match="not 'ideal'"):
        RM.load_plant(sweeps)


def test_tracking_summary_and_plot():
    frame = pd.DataFrame([{"plant": lv, "seed": s, "free_mm": k * (1 + s), "free_peak_mm": 1.0,
                           "contact_lateral_mm": k, "contact_force_mm": -k}
                          for k, lv in enumerate(RM.LEVELS) for s in range(3)])
    t = RM.tracking_summary(frame)
    assert list(t.index) == list(RM.LEVELS)
    assert t.loc["identified", ("free_mm", "mean")] == pytest.approx(2.0)
    assert t.loc["ideal", ("free_mm", "sd")] == 0.0
    RM.plot_tracking(frame)


def test_levels_table_lists_every_plant_level():
    t = RM.levels_table()
    assert list(t.index) == list(RM.LEVELS) and t.loc["identified2x", "friction x identified"] == 2
