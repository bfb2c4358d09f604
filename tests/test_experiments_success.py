"""Tests of the success-rate experiments (paper Table II, ``lfd.paper.success``).

The tables, the comparison and the sweep reading are tested on synthetic per-trial rows and on
a sweep written by :func:`lfd.eval.sweeps.run_sweep` with a stand-in trial function (no
simulation); one real trial checks the path through :func:`lfd.eval.trials.run_trials`.
"""

from __future__ import annotations

import json

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402
import pytest  # noqa: E402

import lfd.eval.sweeps  # noqa: E402
import lfd.eval.trials  # noqa: E402
from lfd.eval.sweeps import wilson_interval  # noqa: E402
from lfd.paper import success as X  # noqa: E402
from lfd.paper.tables import summarize  # noqa: E402

#: Successes per (skill, method) of the synthetic sweep below (out of N_FAKE), None = N/A.
N_FAKE = 20
FAKE = {("press_pcb", "pose"): 0, ("press_pcb", "replay"): 1, ("press_pcb", "ours"): 19,
        ("press_pcb", "manual"): None, ("mount_gear", "pose"): 6, ("mount_gear", "replay"): 8,
        ("mount_gear", "ours"): 20, ("mount_gear", "manual"): None,
        ("insert_shaft", "pose"): 0, ("insert_shaft", "replay"): 0,
        ("insert_shaft", "ours"): 16, ("insert_shaft", "manual"): 18,
        ("slide_peg", "pose"): 2, ("slide_peg", "replay"): 20, ("slide_peg", "ours"): 18,
        ("slide_peg", "manual"): 18,
        ("press_pcb", "paper"): 12, ("mount_gear", "paper"): 17, ("insert_shaft", "paper"): 9,
        ("slide_peg", "paper"): 15, ("press_pcb", "pose-stiff"): 3,
        ("mount_gear", "pose-stiff"): 10, ("insert_shaft", "pose-stiff"): 1,
        ("slide_peg", "pose-stiff"): 4}
REASON = {"press_pcb": "pins_not_seated", "mount_gear": "not_seated",
          "insert_shaft": "no_click", "slide_peg": "not_pushed_down"}


def fake_trial(spec: dict) -> dict:
    """Stand-in for :func:`lfd.eval.sweeps.sweep_trial`: the first FAKE[cell] trials succeed."""
    k = FAKE[(spec["skill"], spec["method"])]
    applicable = k is not None
    ok = applicable and spec["trial"] < k
    key = X.KEY_METRICS[spec["skill"]][0]
    return {"skill": spec["skill"], "method": spec["method"], "trial": spec["trial"],
            "seed": spec["seed"], "success": ok,
            "reason": "success" if ok else REASON[spec["skill"]] if applicable else "n/a",
            "metrics": json.dumps({key: float(spec["trial"])} if applicable else {}),
            "applicable": applicable, "error": "", "wall_s": 0.01}


@pytest.fixture(scope="module")
def sweep_dir(tmp_path_factory):
    d = tmp_path_factory.mktemp("results")
    mp = pytest.MonkeyPatch()
    mp.setattr(lfd.eval.sweeps, "sweep_trial", fake_trial)
    try:
        lfd.eval.sweeps.run_sweep(X.SWEEP_NAME, X.TABLE2_SKILLS, X.SWEEP_METHODS, N_FAKE,
                              X.SWEEP_SEED, n_jobs=1, progress=False, results_dir=d,
                              seed_drawn=X.SWEEP_SEED_DRAWN)
    finally:
        mp.undo()
    return d


@pytest.fixture(scope="module")
def loaded(sweep_dir):
    return X.load_table2_100(sweep_dir / X.SWEEP_NAME)


# --- the paper's numbers ---------------------------------------------------------------------
def test_paper_table2_is_the_papers():
    """Typed from the LaTeX (table:results): rows pose, replay, ours, manual; columns Press-PCB,
    Mount-Gear, Insert-Shaft, Slide-Peg. Our five rows: the paper's "ours" row stands beside
    both our `paper` and `ours`; the sensitivity run has no number in the paper."""
    assert X.TABLE2_SKILLS == ("press_pcb", "mount_gear", "insert_shaft", "slide_peg")
    assert X.TABLE2_METHODS == ("pose", "replay", "paper", "ours", "manual")
    assert X.SENSITIVITY_METHODS == ("pose-stiff",)
    assert X.SWEEP_METHODS == X.TABLE2_METHODS + X.SENSITIVITY_METHODS
    rows = {m: tuple(X.PAPER_TABLE2[m][s] for s in X.TABLE2_SKILLS) for m in X.PAPER_TABLE2}
    assert rows == {"pose": (0, 3, 0, 1), "replay": (0, 4, 0, 2), "ours": (9, 10, 8, 9),
                    "manual": (None, None, 9, 9)}
    assert X.PAPER_TRIALS == 10
    assert [X.paper_count(m, "press_pcb") for m in X.TABLE2_METHODS] == [0, 0, 9, 9, None]
    assert X.paper_count("pose-stiff", "slide_peg") is None
    assert [X.METHOD_LABELS[m] for m in X.TABLE2_METHODS] == [
        "Pose-based", "Demo-replay", "Paper (as written)", "Ours (lfd variant)", "Manual"]
    assert set(X.METHOD_COLORS) >= set(X.SWEEP_METHODS)
    assert [X.SKILL_LABELS[s] for s in X.TABLE2_SKILLS] == [
        "Press-PCB", "Mount-Gear", "Insert-Shaft", "Slide-Peg"]


def test_seeds_are_fresh():
    """The seeds drawn on 2026-12-22 after the defaults were frozen, not tuning seeds, each
    with its date; the book's Table II runs on the report seed."""
    from lfd.provenance import TUNING_SEEDS, check_seed_drawn

    assert (X.REPORT_SEED, X.SWEEP_SEED) == (182182084, 647085946)
    assert check_seed_drawn(X.SWEEP_SEED, X.SWEEP_SEED_DRAWN) == "2026-12-22"
    assert X.REPORT_SEED not in TUNING_SEEDS and X.SWEEP_SEED not in TUNING_SEEDS
    assert X.TABLE2_SEED == X.REPORT_SEED
    assert check_seed_drawn(X.TABLE2_SEED, X.TABLE2_SEED_DRAWN) == "2026-12-22"
    assert X.REPORT_SEED != X.SWEEP_SEED


def test_methods_are_registered():
    for m in X.SWEEP_METHODS:
        assert m in lfd.eval.trials.METHODS
    # manual programs exist for the paper's two skills only (N/A elsewhere)
    assert set(lfd.eval.trials.METHODS["manual"].applies_to) == {"insert_shaft", "slide_peg"}


# --- reading the sweep -------------------------------------------------------------------------
def test_load_round_trip(loaded, sweep_dir):
    assert len(loaded.trials) == N_FAKE * len(FAKE)
    s = loaded.summary.set_index(["skill", "method"])
    for cell, k in FAKE.items():
        if k is None:
            assert pd.isna(s.loc[cell, "successes"])
        else:
            assert int(s.loc[cell, "successes"]) == k
            assert int(s.loc[cell, "trials"]) == N_FAKE
            lo, hi = wilson_interval(k, N_FAKE)
            assert s.loc[cell, "ci_low"] == pytest.approx(lo)
            assert s.loc[cell, "ci_high"] == pytest.approx(hi)
    assert loaded.meta["seed"] == X.SWEEP_SEED
    assert loaded.meta["source"] == str((sweep_dir / X.SWEEP_NAME).resolve())
    # the recorded command is the one sweep_command gives for the same arguments
    assert loaded.meta["command"] == X.sweep_command(trials=N_FAKE, results_dir=sweep_dir)
    assert loaded.meta["missing"] == []
    info = X.sweep_info(loaded.meta)
    assert info["seed"] == X.SWEEP_SEED and info["trials per cell"] == N_FAKE
    assert "mujoco" in info["versions"] and info["command"].startswith("lfd sweep trials")


def test_sweep_command_default():
    cmd = X.sweep_command()
    assert cmd == ("lfd sweep trials --name table2_100 --skills "
                   "press_pcb,mount_gear,insert_shaft,slide_peg --methods "
                   "pose,replay,paper,ours,manual,pose-stiff --trials 100 --seed 647085946 "
                   "--seed-drawn 2026-12-22 --perception calibrated")
    assert "--dir" in X.sweep_command(results_dir="/tmp/x")


def test_resolve_sweep(tmp_path, monkeypatch):
    monkeypatch.delenv(X.SWEEP_ENV, raising=False)
    monkeypatch.chdir(tmp_path)
    d, name = X.resolve_sweep()
    assert name == "table2_100" and d == X._repo_root() / "data" / "results"
    (tmp_path / "data" / "results").mkdir(parents=True)
    (tmp_path / "data" / "results" / "table2_100.json").write_text("{}")
    assert X.resolve_sweep() == (X.Path("data/results"), "table2_100")
    for p in ("/tmp/p/pilot", "/tmp/p/pilot.csv", "/tmp/p/pilot.json"):
        assert X.resolve_sweep(p) == (X.Path("/tmp/p"), "pilot")
    assert X.resolve_sweep(tmp_path) == (tmp_path, "table2_100")
    monkeypatch.setenv(X.SWEEP_ENV, "/somewhere/mine")
    assert X.resolve_sweep() == (X.Path("/somewhere"), "mine")


def test_missing_sweep_names_file_and_command(tmp_path):
    with pytest.raises(FileNotFoundError) as e:
        X.load_table2_100(tmp_path / "table2_100")
    msg = str(e.value)
    assert str(tmp_path / "table2_100.csv") in msg
    assert X.sweep_command() in msg and X.SWEEP_ENV in msg


def test_incomplete_or_failed_sweep_is_an_error(loaded, sweep_dir, tmp_path):
    df = loaded.trials
    part = df[~((df["skill"] == "slide_peg") & (df["method"] == "manual"))]
    with pytest.raises(ValueError, match="slide_peg/manual"):
        X.check_cells(part)
    assert X.check_cells(part, allow_missing=True) == ["slide_peg/manual"]
    # a stored sweep without the paper row is read with allow_missing, the cells named
    csv = (sweep_dir / f"{X.SWEEP_NAME}.csv").read_text().splitlines()
    old = [line for line in csv if ",paper," not in line]
    (tmp_path / "old.csv").write_text("\n".join(old) + "\n")
    (tmp_path / "old.json").write_text((sweep_dir / f"{X.SWEEP_NAME}.json").read_text())
    with pytest.raises(ValueError, match="press_pcb/paper"):
        X.load_table2_100(tmp_path / "old")
    res = X.load_table2_100(tmp_path / "old", allow_missing=True)
    assert res.meta["missing"] == [f"{s}/paper" for s in X.TABLE2_SKILLS]
    assert "Paper (as written)" not in X.success_table(res.summary).index
    bad = df.copy()
    bad.loc[3, "error"] = "RuntimeError: boom"
    assert X.check_cells(bad) == []  # a raised trial is no missing cell ...
    r = bad.loc[3]
    want = f"{r['skill']}/{r['method']} seed {r['seed']}: RuntimeError: boom"
    assert X.raised_trials(bad) == [want]
    note = X.missing_note({"missing": [], "raised": X.raised_trials(bad)})
    assert "1 trial(s) raised" in note and "boom" in note  # ... and the page says so


# --- tables ------------------------------------------------------------------------------------
def test_success_table(loaded):
    t = X.success_table(loaded.summary)
    assert list(t.index) == ["Pose-based", "Demo-replay", "Paper (as written)",
                             "Ours (lfd variant)", "Manual"]
    assert list(t.columns.get_level_values(0).unique()) == [
        "Press-PCB", "Mount-Gear", "Insert-Shaft", "Slide-Peg"]
    assert t.loc["Ours (lfd variant)", ("Press-PCB", "lfd")] == "19/20"
    assert t.loc["Ours (lfd variant)", ("Press-PCB", "paper")] == "9/10"
    assert t.loc["Paper (as written)", ("Press-PCB", "lfd")] == "12/20"
    assert t.loc["Paper (as written)", ("Press-PCB", "paper")] == "9/10"
    assert t.loc["Manual", ("Mount-Gear", "lfd")] == "N/A"
    assert t.loc["Manual", ("Mount-Gear", "paper")] == "N/A"
    assert t.loc["Demo-replay", ("Slide-Peg", "lfd")] == "20/20"
    plain = X.success_table(loaded.summary, paper=False)
    assert plain.loc["Manual", "Insert-Shaft"] == "18/20"


def test_failure_table(loaded):
    f = X.failure_table(loaded.summary)
    assert f.loc["Ours (lfd variant)", "Press-PCB"] == "pins_not_seated 1"
    assert f.loc["Paper (as written)", "Press-PCB"] == "pins_not_seated 8"
    assert "Pose-based at ours' free-space stiffness" not in f.index
    assert f.loc["Demo-replay", "Slide-Peg"] == "-"
    assert f.loc["Manual", "Press-PCB"] == "N/A"
    s = pd.DataFrame({"skill": ["slide_peg"] * 3, "method": ["pose"] * 3,
                      "success": [False, False, True],
                      "reason": ["not_attached", "teeth_not_aligned", "success"]})
    summ = summarize(s)
    full = pd.concat([loaded.summary[~((loaded.summary["skill"] == "slide_peg")
                                       & (loaded.summary["method"] == "pose"))], summ])
    assert X.failure_table(full).loc["Pose-based", "Slide-Peg"] == (
        "not_attached 1, teeth_not_aligned 1")


def test_metric_table(loaded):
    m = X.metric_table(loaded.trials)
    col = "Press-PCB: peak press force [N]"
    assert m.loc["Ours (lfd variant)", col] == (
        f"{np.median(np.arange(N_FAKE)):.1f} [0.0, {N_FAKE - 1:.1f}]")
    assert m.loc["Manual", col] == "N/A"
    rows = pd.DataFrame([{"skill": "slide_peg", "method": "pose", "success": False,
                          "metrics": {"washer_travel_mm": -0.0001}, "applicable": True}])
    other = loaded.trials[~((loaded.trials["skill"] == "slide_peg")
                            & (loaded.trials["method"] == "pose"))]
    m2 = X.metric_table(pd.concat([other, rows], ignore_index=True))
    assert m2.loc["Pose-based", "Slide-Peg: washer travel [mm]"] == "0.0 [0.0, 0.0]"


def test_compare_with_paper(loaded):
    from scipy.stats import fisher_exact

    c = X.compare_with_paper(loaded.summary).set_index(["skill", "method"])
    assert len(c) == 18  # 20 cells minus the two N/A; pose-stiff has no number in the paper
    assert "pose-stiff" not in set(c.index.get_level_values("method"))
    assert c.loc[("press_pcb", "paper"), "paper"] == c.loc[("press_pcb", "ours"), "paper"] == 9
    assert c.loc[("press_pcb", "paper"), "paper_row"] == "ours"
    assert ("press_pcb", "manual") not in c.index
    r = c.loc[("slide_peg", "replay")]
    assert r["successes"] == 20 and r["paper"] == 2
    assert r["p_fisher"] == pytest.approx(fisher_exact([[20, 0], [2, 8]])[1])
    assert r["verdict"] == "lfd higher" and not r["paper_in_ci"]
    assert c.loc[("press_pcb", "ours"), "verdict"] == "consistent"
    assert c.loc[("press_pcb", "ours"), "paper_in_ci"]
    lo, hi = wilson_interval(9, 10)
    assert c.loc[("press_pcb", "ours"), "paper_ci_low"] == pytest.approx(lo)
    assert c.loc[("press_pcb", "ours"), "paper_ci_high"] == pytest.approx(hi)


def test_plot_rates(loaded):
    fig = X.plot_rates(loaded.summary)
    ax = fig.axes[0]
    assert [t.get_text() for t in ax.get_xticklabels()] == [
        "Press-PCB", "Mount-Gear", "Insert-Shaft", "Slide-Peg"]
    assert sum(t.get_text() == "N/A" for t in ax.texts) == 2
    labels = ax.get_legend_handles_labels()[1]
    assert "Ours (lfd variant), n = 20" in labels and "paper (out of 10)" in labels
    assert "Paper (as written), n = 20" in labels
    assert sum(label == "paper (out of 10)" for label in labels) == 1
    plt.close(fig)


# --- running Table II --------------------------------------------------------------------------
def test_records_frame_and_errors():
    recs = [{"skill": "a", "method": "m", "seed": 5, "success": True, "reason": "success",
             "metrics": {"x": 1}, "build_s": 0.5, "run_s": 1.0},
            {"skill": "a", "method": "m", "seed": 6, "success": False, "reason": "r"}]
    df = X.records_frame(recs)
    assert list(df["trial"]) == [0, 1] and df.loc[0, "wall_s"] == 1.5
    assert list(df.columns) == lfd.eval.sweeps.TRIAL_COLUMNS
    with pytest.raises(ValueError, match="lacks reason"):
        X.records_frame([{"skill": "a", "method": "m", "seed": 1, "success": True}])
    with pytest.raises(ValueError, match="trials must be"):
        X.run_table2(trials=0)


def test_run_table2_real_trial():
    """One real trial through lfd.eval.trials.run_trials on a tuning seed (the fresh seeds are
    the lead's reported runs): manual is N/A on mount_gear, and replay gives a verdict from the
    physical check (about 2 s); the record says the seed is a tuning one."""
    res = X.run_table2(trials=1, seed=7, skills=["mount_gear"], methods=["manual", "replay"],
                       n_jobs=1)
    s = res.summary.set_index("method")
    assert pd.isna(s.loc["manual", "successes"]) and s.loc["manual", "failures"] == "N/A"
    assert int(s.loc["replay", "trials"]) == 1
    assert res.trials.loc[res.trials["method"] == "replay", "seed"].item() == (
        lfd.eval.trials.trial_seed(7, 0))
    assert res.meta["seed"] == 7 and res.meta["source"] == "run"
    assert res.meta["seed_drawn"] is None and res.meta["provenance"]["tuning"]
    assert res.meta["perception"] == "calibrated"
    assert "a **tuning** seed" in X.build_note(res.meta)
    assert X.KEY_METRICS["mount_gear"][0] in res.trials.iloc[1]["metrics"]


def test_run_table2_records_the_fresh_seed():
    """A fresh seed carries its drawing date into the run's record (checked on a cell where
    the method does not apply, so no scene of the fresh seed is evaluated here)."""
    res = X.run_table2(trials=1, seed=X.REPORT_SEED, skills=["mount_gear"], methods=["manual"],
                       n_jobs=1, seed_drawn="2026-12-22")
    assert res.meta["seed"] == X.REPORT_SEED and res.meta["provenance"]["seed"] == X.REPORT_SEED
    assert res.meta["seed_drawn"] == "2026-12-22"
    assert res.meta["provenance"]["seed_drawn"] == "2026-12-22"
    assert X.build_note(res.meta).startswith("Computed now, by this build")
    assert f"base seed {X.REPORT_SEED}, drawn 2026-12-22" in X.build_note(res.meta)
    assert int(res.trials["applicable"].sum()) == 0


def test_peak_contact():
    from types import SimpleNamespace

    t = np.linspace(0.0, 1.0, 101)
    z = 0.1 - 0.05 * t  # moving down at 5 cm/s
    zt = z + 0.002  # set-point 2 mm above: the arm is 2 mm beyond it
    fz = np.where(np.abs(t - 0.5) < 1e-9, 30.0, 1.0)  # environment pushes up at t = 0.5
    pose = np.zeros((101, 7))
    target = np.zeros((101, 7))
    wrench = np.zeros((101, 6))
    pose[:, 2], target[:, 2], wrench[:, 2] = z, zt, fz
    pc = X.peak_contact(SimpleNamespace(t=t, pose=pose, target=target, wrench=wrench))
    assert pc["t"] == pytest.approx(0.5) and pc["force"] == pytest.approx(30.0)
    assert pc["beyond_mm"] == pytest.approx(2.0) and pc["sign"] == -1.0
    assert pc["v"] == pytest.approx(-0.05)
    with pytest.raises(ValueError, match="fewer than 2"):
        X.peak_contact(SimpleNamespace(t=t[:1], pose=pose[:1], target=target[:1],
                                       wrench=wrench[:1]))


def test_nox_reruns_the_pages_sweep():
    """``nox -s sweeps`` writes table2_100 with the command the page shows (and records)."""
    import ast
    import shlex
    from pathlib import Path

    tree = ast.parse((Path(__file__).resolve().parents[1] / "noxfile.py").read_text())
    sweeps = next(ast.literal_eval(n.value) for n in tree.body if isinstance(n, ast.Assign)
                  and any(getattr(t, "id", None) == "SWEEPS" for t in n.targets))
    cmd = next(c for c in sweeps if "table2_100" in c)
    assert cmd[:cmd.index("--jobs")] == shlex.split(X.sweep_command())
