"""The tables and values of the Robustness page (lfd.paper.robustness_page) on small synthetic
sweeps written in the format of ``lfd sweep trials`` and read back."""

from __future__ import annotations

import json

import pytest

from lfd.eval import sweeps
from lfd.paper import robustness_page as page
from lfd.sim.tasks import params as P

LEVELS = ("exact", "camera")
N = 10


def rows_of(level: str, successes: dict) -> list[dict]:
    """``N`` trials per (skill, method) at ``level``; ``successes[(skill, method)]`` per level
    as ``{level: k}`` (first k trials succeed). Trial i has the error i/2 mm at ``camera`` (0 at
    exact), and a failed press_pcb trial has its worst press 3 mm from its site."""
    rows = []
    for (skill, method), ks in successes.items():
        for i in range(N):
            ok = i < ks[level]
            metrics = ({"press_site_dist_mm": [0.5, 0.4 if ok else 3.0]} if skill == "press_pcb"
                       else {"peg_radial_mm": 0.2 if ok else 1.5})
            err = 0.0 if level == "exact" else 0.5 * i
            rows.append({"skill": skill, "method": method, "trial": i, "seed": 100 + i,
                         "perception": level, "perception_pos_mm": err,
                         "perception_yaw_deg": err / 3, "success": ok,
                         "reason": "success" if ok else ("missed_pin" if skill == "press_pcb"
                                                         else "not_attached"),
                         "metrics": sweeps.metrics_json(metrics), "applicable": True,
                         "error": "", "wall_s": 1.0})
    return rows


COUNTS = {("press_pcb", "ours"): {"exact": 10, "camera": 4},
          ("press_pcb", "pose-stiff"): {"exact": 2, "camera": 2},
          ("slide_peg", "ours"): {"exact": 9, "camera": 8},
          ("slide_peg", "newthing"): {"exact": 5, "camera": 0}}


def write(tmp_path, levels=LEVELS, counts=COUNTS):
    for lv in levels:
        stem = tmp_path / page.sweep_name(lv)
        stem.with_suffix(".csv").write_text(sweeps.csv_text(rows_of(lv, counts),
                                                            sweeps.TRIAL_COLUMNS))
        stem.with_suffix(".json").write_text(json.dumps(
            {"seed": 3, "trials": N, "skills": ["press_pcb", "slide_peg"],
             "methods": ["ours", "pose-stiff"], "commit": "0123456789abcdef", "perception": lv,
             "source_hash": "fedcba9876543210fedcba", "created": "2026-12-22T05:00:00+00:00"}))
    return tmp_path


def test_missing_level_names_the_file_and_the_command(tmp_path):
    write(tmp_path, levels=("exact",))
    with pytest.raises(FileNotFoundError) as e:
        page.load_robustness(tmp_path, LEVELS)
    msg = str(e.value)
    assert "robustness_camera.csv" in msg and "robustness_exact" not in msg
    assert ("lfd sweep trials --name robustness_camera --skills press_pcb,slide_peg --methods "
            "ours,pose-stiff --trials 10 --seed 3 --tuning --perception camera") in msg


def test_command_in_the_repository_has_no_dir(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)  # no data/results here: the repository's is read
    monkeypatch.delenv(page.DIR_ENV, raising=False)
    assert page.results_dir() == page.Path(page.__file__).parents[2] / "data" / "results"
    with pytest.raises(FileNotFoundError) as e:
        page.load_robustness(levels=("no_such_level",))
    assert str(e.value).endswith(
        "lfd sweep trials --name robustness_no_such_level --skills press_pcb,mount_gear,"
        "insert_shaft,slide_peg --methods pose,replay,paper,ours,manual --trials "
        f"{page.SWEEP_TRIALS} --seed {page.SWEEP_SEED} --seed-drawn {page.SWEEP_SEED_DRAWN} "
        "--perception no_such_level --jobs 2")


def test_directory_from_the_environment(tmp_path, monkeypatch):
    monkeypatch.setenv(page.DIR_ENV, str(tmp_path))
    assert page.results_dir() == tmp_path
    assert page.results_dir("/x") == page.Path("/x")


def test_wrong_level_in_a_file(tmp_path):
    write(tmp_path)
    (tmp_path / "robustness_camera.csv").write_text(
        sweeps.csv_text(rows_of("exact", COUNTS), sweeps.TRIAL_COLUMNS))
    with pytest.raises(ValueError, match="not 'camera'"):
        page.load_robustness(tmp_path, LEVELS)


def test_tables(tmp_path):
    res = page.load_robustness(write(tmp_path), LEVELS)
    assert res.trials["perception_pos_mm"].dtype == float and res.levels == LEVELS
    assert page.methods_of(res.trials) == ["pose-stiff", "ours", "newthing"]
    summary = page.summary_by_level(res.trials)
    table = page.success_table(summary)
    assert list(table.columns) == list(LEVELS)
    assert table.loc[("Press-PCB", "ours (lfd)"), "camera"] == "4/10"
    assert table.loc[("Press-PCB", "pose-based (stiff)"), "exact"] == "2/10"
    assert table.loc[("Slide-Peg", "newthing"), "camera"] == "0/10"
    fails = page.failure_table(summary)
    assert fails.loc[("Press-PCB", "ours (lfd)"), "camera"] == "missed_pin 6"
    assert fails.loc[("Press-PCB", "ours (lfd)"), "exact"] == "-"
    bins = page.error_bins(res.trials[res.trials["method"] == "ours"])
    # camera trials 0..9 have 0, 0.5, ..., 4.5 mm; exact ones 0: the first bin holds 10 + 1
    assert bins.loc[("Press-PCB", "ours (lfd)"), "0-0.5 mm"] == "11/11"
    assert ">= 5 mm" not in bins  # no trial there: the empty bin is left out
    assert bins.loc[("Press-PCB", "ours (lfd)"), "3-5 mm"] == "0/4"


def test_tolerances(tmp_path):
    res = page.load_robustness(write(tmp_path), LEVELS)
    t = page.tolerance_frame(res.trials)
    pcb = t[(t["skill"] == "press_pcb") & ~t["success"]]
    assert (pcb["tol_metric_mm"] == 3.0).all()  # the worst press
    assert (pcb["tol_mm"] == 1e3 * P.PCB_SITE_TOL).all()
    table = page.tolerance_table(res.trials)
    assert table.loc["Press-PCB", "camera: failed, median"] == "3.00"
    assert "PCB_SITE_TOL" in table.loc["Press-PCB", "threshold [mm]"]
    assert page.TOLERANCES["slide_peg"].tol_mm == pytest.approx(1e3 * P.PEG_ATTACH_TOL)
    assert page.TOLERANCES["insert_shaft"].margin_mm > 1e3 * P.HOLE_CHAMFER


def test_values(tmp_path):
    res = page.load_robustness(write(tmp_path), LEVELS)
    summary = page.summary_by_level(res.trials)
    v = page.robustness_values(res, summary)
    assert v["n_trials"] == "10" and v["n_collapses"] == 2
    assert (v["ours_first_k"], v["ours_first_n"], v["ours_last_k"]) == (19, 20, 12)
    assert (v["pose_stiff_first_k"], v["pose_stiff_last_n"]) == (2, 10)
    assert v["camera_xy_mm"] == pytest.approx(1e3 * P.PERCEPTION["camera"].sigma_xy)
    assert v["camera_rms_mm"] > v["camera_xy_mm"] and v["exact_rms_mm"] == 0.0
    assert v["tightest_mm"] == min(t.margin_mm for t in page.TOLERANCES.values())
    lines = v["collapse_text"].splitlines()
    assert lines[0].startswith("- **Press-PCB, ours (lfd)**: 10/10 at `exact`, 4/10 at `camera`;"
                               " failures there: `missed_pin` 6; frame error of the failed "
                               "trials 3.2 mm (median), of the successful 0.8 mm")
    assert "6 of 6 beyond the margin 2.0 mm (`PCB_SITE_TOL`)" in lines[0]
    assert lines[1].startswith("- **Slide-Peg, newthing**: 5/10")
    # ours falls on Press-PCB, newthing on the peg; pose-stiff never works, so never falls
    assert v["holds_text"] == "pose-based (stiff) (2/10 at `exact`, 2/10 at `camera`)"
    assert page.collapses(summary, drop=0.7) == []


def test_levels_and_provenance(tmp_path):
    levels = page.levels_table()
    assert list(levels.index) == list(P.PERCEPTION) == list(page.LEVELS)
    assert levels.loc["camera", "sigma yaw [deg]"] == pytest.approx(1.0)
    assert levels.loc["exact", "sigma x, y [mm]"] == 0.0
    res = page.load_robustness(write(tmp_path), LEVELS)
    note = page.provenance_table(res).loc["camera", "provenance"]
    # a record without a results hash is stale, whatever else it says
    assert note.startswith("No provenance recorded: treat as stale.")
    assert note.endswith("10 trials per cell.") and "**" not in note
    assert page.method_label("paper") == "paper (literal)" and page.method_label("x") == "x"
    assert page.method_color("ours", ["x", "ours"]) == page.METHOD_COLORS["ours"]
    assert page.method_color("y", ["x", "ours", "y"]) == page.OTHER_COLORS[1]


def test_figures(tmp_path):
    res = page.load_robustness(write(tmp_path), LEVELS)
    summary = page.summary_by_level(res.trials)
    fig = page.plot_success(summary)
    lines = [len(ax.lines) > 0 for ax in fig.axes[:2]]
    assert lines == [True, True]  # a panel per skill, each with its methods' curves
    assert [ax.get_title() for ax in fig.axes[:2]] == ["Press-PCB", "Slide-Peg"]
    for fig in (page.plot_error_strip(res.trials), page.plot_tolerance(res.trials)):
        # two panels, each with a filled and an open scatter per method of its skill
        assert [len(ax.collections) for ax in fig.axes] == [4, 4]
    page.plt.close("all")
