"""Tests of lfd.eval.ablations: variant names and options, registry, demo selection, the sweep's
files and the summaries the book reads (no simulation: trials are replaced by a fake where
needed)."""

from __future__ import annotations

import inspect
import json
import math
import shutil

import numpy as np
import pandas as pd
import pytest

import lfd.eval.ablations as A
from lfd.demo import load_demos
from lfd.eval.methods import demo_root
from lfd.paper.tables import ablations as AT
from lfd.skill import TABLE_I, ForcefulSkill

_OPTIONS = {n: p.default for n, p in inspect.signature(ForcefulSkill.__init__).parameters.items()
            if p.default is not inspect.Parameter.empty and n not in ("skill",)}


def _attrs(skill: ForcefulSkill) -> dict:
    return {"use_force": skill.use_force, "optimize_stiffness": skill.optimize_stiffness,
            "objective": skill.objective, "manifold": skill.manifold,
            "attractor_iterations": skill.attractor_iterations,
            "stiffness_mean": skill.stiffness_mean, "shrinkage": skill.shrinkage,
            "n_components": skill.n_components, "frames": skill.frame_names,
            "stiffness_prior": skill.stiffness_prior}


# --- names and options ----------------------------------------------------------------------
@pytest.mark.parametrize("name,changed", [
    ("ours-fixedK", {"optimize_stiffness": False}),
    ("ours-noprior", {"stiffness_prior": None}),
    ("ours-paperobj", {"objective": "paper"}),
    ("ours-euclid", {"manifold": "euclidean"}),
    ("ours-singlepass", {"stiffness_mean": "model", "attractor_iterations": 0}),
    ("ours-N12", {"n_components": 12}),
])
def test_variant_changes_only_its_option(name, changed):
    ab = A.ablation(name)
    assert ab.options == changed
    ref = _attrs(ForcefulSkill.for_skill("insert_shaft"))
    var = _attrs(ForcefulSkill.for_skill("insert_shaft", **ab.options))
    diff = {k for k in ref if ref[k] != var[k]}
    # the MAP prior is defined for the wls objective only: the paper objective implies none
    implied = {"stiffness_prior"} if changed.get("objective") == "paper" else set()
    assert diff == set(changed) | implied
    for k, v in changed.items():
        assert var[k] == v
        if k != "n_components":  # a real change of a default (N's default is Table I's)
            assert _OPTIONS[k] != v


def test_reference_and_m_variant_have_no_options():
    assert A.ablation("ours").options == {} and A.ablation("ours").group == "reference"
    m = A.ablation("ours-M3")
    assert (m.group, m.value, m.n_demos, m.options) == ("M", 3, 3, {})
    n = A.ablation("ours-N40")
    assert (n.group, n.value, n.n_demos) == ("N", 40, None)
    assert set(A.ablation("ours-N40").as_dict()) >= {"name", "group", "options", "n_demos"}


@pytest.mark.parametrize("bad", ["ours-Nx", "ours-N", "ours-N0", "ours-M0", "foo", "ours-K3",
                                 "ours-n12", "pose-N12", ""])
def test_bad_names_error(bad):
    with pytest.raises(ValueError, match="ablation|>= 1"):
        A.ablation(bad)


def test_non_string_name():
    with pytest.raises(TypeError):
        A.ablation(12)


# --- registry -------------------------------------------------------------------------------
def test_registry_names_and_plugin():
    import lfd.eval.methods as M
    import lfd.eval.trials as E

    expected = ({"ours-fixedK", "ours-noprior", "ours-paperobj", "ours-singlepass", "ours-euclid",
                 "ours-eq5rot", "ours-nocap"}
                | {f"ours-N{n}" for n in A.N_GRID} | {f"ours-M{m}" for m in A.M_GRID})
    assert set(A.EVALUATION_METHODS) == expected
    assert E.METHODS is M.METHODS  # one registry, complete once lfd.eval.trials is imported
    for name in expected:
        assert E.METHODS[name] is A.EVALUATION_METHODS[name]
    assert E.METHODS["ours"] is M.EVALUATION_METHODS["ours"]  # the reference is not replaced


def test_register_ablation():
    import lfd.eval.trials as E

    assert A.register_ablation("ours-N41") == "ours-N41"
    assert "ours-N41" in E.METHODS
    assert "N = 41" in E.METHODS["ours-N41"].__doc__
    with pytest.raises(ValueError, match="unknown ablation"):
        A.register_ablation("ours-bogus")
    with pytest.raises(ValueError, match="unknown method"):
        E.run_trial("insert_shaft", "ours-N999", 0)


# --- cells ----------------------------------------------------------------------------------
def test_sweep_cells_leave_out_table_one():
    from lfd.sim.datasets import TABLE_I_M

    cells = A.sweep_cells()
    assert len(cells) == len(set(cells))
    for s in A.SWEEP_SKILLS:
        for m in ("ours", *[n for n in A.ABLATIONS if n != "ours"]):
            assert (s, m) in cells
    for s in A.CURVE_SKILLS:
        assert (s, f"ours-N{TABLE_I[s][1]}") not in cells
        assert (s, f"ours-M{TABLE_I_M[s]}") not in cells
        for m in A.M_GRID:
            assert ((s, f"ours-M{m}") in cells) == (m != TABLE_I_M[s])
    assert not any(m.startswith(("ours-N", "ours-M")) for s, m in cells
                   if s not in A.CURVE_SKILLS)
    # the cells of one skill are contiguous
    skills = [s for s, _ in cells]
    assert skills == sorted(skills, key=skills.index)


@pytest.mark.parametrize("kw", [{"skills": ["nope"]}, {"n_grid": [0]}, {"m_grid": [2.5]},
                                {"variants": ["ours-N6"]}, {"variants": ["bogus"]}])
def test_sweep_cells_bad_input(kw):
    with pytest.raises(ValueError):
        A.sweep_cells(**kw)


# --- demonstrations -------------------------------------------------------------------------
def test_ablation_demos_subset_and_extra(tmp_path):
    base = load_demos(demo_root() / "insert_shaft")
    one = A.ablation_demos("insert_shaft", 1)
    assert len(one) == 1 and np.array_equal(one[0].pose, base[0].pose)
    assert len(A.ablation_demos("insert_shaft", len(base))) == len(base)
    # beyond data/demos: the next files of the extra cache (here a fake cache of 6 files)
    extra = tmp_path / "extra"
    (extra / "insert_shaft").mkdir(parents=True)
    src = sorted((demo_root() / "insert_shaft").glob("demo_*.npz"))
    for i in range(max(A.M_GRID)):
        shutil.copy(src[(i + 1) % len(src)], extra / "insert_shaft" / f"demo_{i:03d}.npz")
    got = A.ablation_demos("insert_shaft", len(base) + 1, extra_root=extra)
    assert len(got) == len(base) + 1
    for d, b in zip(got[: len(base)], base, strict=True):  # data/demos first
        assert np.array_equal(d.pose, b.pose)
    # the (M+1)-th is file M of the cache (a copy of demo (M+1) % M here)
    assert np.array_equal(got[-1].pose, base[(len(base) + 1) % len(base)].pose)


@pytest.mark.parametrize("m", [0, -1, 1.5, True])
def test_ablation_demos_bad_m(m):
    with pytest.raises(ValueError, match="positive integer"):
        A.ablation_demos("insert_shaft", m)


def test_missing_demos(tmp_path):
    with pytest.raises(FileNotFoundError, match="lfd demos"):
        A.ablation_demos("insert_shaft", 1, root=tmp_path)
    with pytest.raises(FileNotFoundError, match="lfd demos"):
        A.fit_ablation("insert_shaft", "ours-fixedK", root=tmp_path)


def test_extra_demo_root_env(monkeypatch, tmp_path):
    monkeypatch.setenv("LFD_EXTRA_DEMO_ROOT", str(tmp_path))
    assert A.extra_demo_root() == tmp_path
    assert A.extra_demo_record("insert_shaft") is None
    monkeypatch.delenv("LFD_EXTRA_DEMO_ROOT")
    assert A.extra_demo_root().parts[-2:] == ("data", "extra_demos")


# --- learning -------------------------------------------------------------------------------
def test_learning_record_of_a_small_skill():
    r = A.learning_record("pick_shaft", "ours-N4", repeats=1)
    assert (r["n_components"], r["group"], r["value"], r["n_demos"]) == (4, "N", 4, 3)
    # 2 frames x 4 components x (6 + 21) + 2 x 3
    assert r["n_params"] == 2 * 4 * 27 + 6
    assert math.isclose(r["bic"], -2 * r["loglik"] + r["n_params"] * math.log(r["n_samples"]))
    assert r["learn_total_s"] >= r["learn_stiffness_s"] > 0
    assert 400 - 1e-6 <= r["K_trans_max"] <= 3000 + 1e-6
    with pytest.raises(ValueError, match="repeats"):
        A.learning_record("pick_shaft", "ours-N4", repeats=0)


def test_fixed_stiffness_is_the_initial_gain():
    s = A.fit_ablation("pick_shaft", "ours-fixedK")
    assert s.stiffness is None
    assert np.allclose(s.K, s.K_p[None])


# --- the sweep's files (trials faked) ---------------------------------------------------------
def _fake_trial(spec):
    ok = (spec["trial"] + len(spec["method"])) % 3 != 0
    return {"skill": spec["skill"], "method": spec["method"], "trial": spec["trial"],
            "seed": spec["seed"], "success": ok, "reason": "success" if ok else "no_click",
            "metrics": "{}", "applicable": True, "error": "", "wall_s": 1.0}


def _fake_learning(spec):
    if spec["method"] == "ours-M1":
        raise RuntimeError("no fit")
    return {"skill": spec["skill"], "method": spec["method"],
            "group": A.ablation(spec["method"]).group, "value": A.ablation(spec["method"]).value,
            "learn_total_s": 1.0, "converged": True}


def test_run_ablations_files(tmp_path, monkeypatch):
    monkeypatch.setattr(A, "_trial_job", _fake_trial)
    monkeypatch.setattr(A, "_learning_job", _fake_learning)
    kw = dict(skills=["insert_shaft"], curve_skills=["insert_shaft"], n_grid=[6, 23],
              m_grid=[1], variants=["ours-paperobj"], results_dir=tmp_path, progress=False)
    summary, df, learning = AT.run_ablations(3, 5, name="pilot", **kw)
    cells = [("insert_shaft", m) for m in ("ours", "ours-paperobj", "ours-N6", "ours-M1")]
    assert list(dict.fromkeys(zip(df["skill"], df["method"]))) == cells
    assert len(df) == 12 and list(learning["method"]) == [m for _, m in cells]
    trials, learn2, meta = AT.load_ablations("pilot", tmp_path)
    assert len(trials) == 12 and len(learn2) == 4
    assert learn2["learn_total_s"].dtype.kind == "f" and learn2["value"].dtype.kind == "f"
    bad = learn2[learn2["method"] == "ours-M1"].iloc[0]
    assert "no fit" in bad["error"] and np.isnan(bad["learn_total_s"])
    assert meta["learning_errors"] == 1
    assert list(learn2["converged"]) == [True, True, True, False]
    assert meta["trials"] == 3 and meta["seed"] == 5 and meta["cells"] == [list(c) for c in cells]
    assert meta["command"].startswith(
        "lfd sweep ablations --name pilot --trials 3 --seed 5 --tuning")
    assert "--dir" in meta["command"]
    assert meta["ablations"]["ours-paperobj"]["options"] == {"objective": "paper"}
    assert meta["defaults"]["objective"] == _OPTIONS["objective"]
    assert {"provenance", "wall_s", "learn_wall_s", "errors"} <= set(meta)
    assert meta["provenance"]["seed"] == 5 and meta["provenance"]["tuning"]
    from lfd.eval.trials import trial_seed

    assert list(trials["seed"][:3]) == [trial_seed(5, i) for i in range(3)]
    json.dumps(meta)  # plain JSON


def test_run_ablations_bad_input(tmp_path):
    with pytest.raises(ValueError, match="trials"):
        AT.run_ablations(0, results_dir=tmp_path)
    with pytest.raises(ValueError, match="file stem"):
        AT.run_ablations(1, name="../x", results_dir=tmp_path)
    with pytest.raises(ValueError, match="on_error"):
        AT.run_ablations(1, on_error="ignore", results_dir=tmp_path)


def test_load_missing_sweep(tmp_path):
    with pytest.raises(FileNotFoundError, match="lfd sweep ablations"):
        AT.load_ablations("ablations", tmp_path)


def test_cli_list_and_errors(capsys):
    from lfd.cli import main

    assert main(["sweep", "ablations", "--list", "--skills", "slide_peg",
                 "--curve-skills", ""]) == 0
    out = capsys.readouterr().out
    assert "ours-euclid" in out and "ours-N" not in out
    assert main(["sweep", "ablations", "--list", "--skills", "nope"]) == 2
    assert "unknown skill 'nope'" in capsys.readouterr().err
    assert main(["sweep", "ablations", "--n-grid", "a,b", "--tuning"]) == 2
    assert "--n-grid: expected comma-separated numbers" in capsys.readouterr().err


# --- summaries ------------------------------------------------------------------------------
def _trials(counts: dict) -> pd.DataFrame:
    rows = []
    for (skill, method), (k, n) in counts.items():
        rows += [{"skill": skill, "method": method, "trial": i, "success": i < k,
                  "reason": "success" if i < k else "no_click", "applicable": True, "error": ""}
                 for i in range(n)]
    return pd.DataFrame(rows)


def test_summaries():
    df = _trials({("insert_shaft", "ours"): (9, 10), ("insert_shaft", "ours-paperobj"): (2, 10),
                  ("insert_shaft", "ours-N6"): (5, 10), ("press_pcb", "ours"): (10, 10),
                  ("press_pcb", "ours-paperobj"): (3, 10)})
    s = AT.variant_summary(df)
    assert list(s["group"]) == ["reference", "objective", "N", "reference", "objective"]
    c = AT.curve_summary(df, "N")
    assert list(c["value"]) == [6, 23] and list(c["successes"]) == [5, 9]
    with pytest.raises(ValueError):
        AT.curve_summary(df, "K")
    cmp = AT.compare_to_reference(df)
    row = cmp[(cmp.skill == "insert_shaft") & (cmp.method == "ours-paperobj")].iloc[0]
    assert row["ours"] == "9/10" and row["variant"] == "2/10"
    assert math.isclose(row["delta_rate"], -0.7) and row["fisher_p"] < 0.01
    ch = AT.choose_objective(df)
    assert (ch["default_successes"], ch["default_trials"], ch["paper_successes"]) == (19, 20, 5)
    assert ch["choice"] == "wls" and ch["p"] < 0.05
    tie = AT.choose_objective(_trials({("slide_peg", "ours"): (5, 10),
                                      ("slide_peg", "ours-paperobj"): (6, 10)}))
    assert tie["choice"] == "wls" and "no significant" in tie["reason"]
    with pytest.raises(ValueError, match="ours-paperobj"):
        AT.choose_objective(_trials({("slide_peg", "ours"): (5, 10)}))


def test_learning_curve():
    lrn = pd.DataFrame([
        {"skill": "insert_shaft", "method": "ours", "group": "reference", "bic": 3.0, "error": ""},
        {"skill": "insert_shaft", "method": "ours-N30", "group": "N", "bic": 2.0, "error": ""},
        {"skill": "insert_shaft", "method": "ours-N6", "group": "N", "bic": 1.0, "error": ""},
        {"skill": "insert_shaft", "method": "ours-M1", "group": "M", "bic": 1.0, "error": ""},
        {"skill": "slide_peg", "method": "ours", "group": "reference", "bic": 1.0, "error": ""},
        {"skill": "insert_shaft", "method": "ours-N12", "group": "N", "error": "Boom: x"},
    ])
    c = AT.learning_curve(lrn, "N")
    assert list(c["method"]) == ["ours-N6", "ours", "ours-N30"]
    assert list(c["value"]) == [6, TABLE_I["insert_shaft"][1], 30]
    m = AT.learning_curve(lrn, "M")
    assert list(m["value"]) == [1, 2]
    with pytest.raises(ValueError):
        AT.learning_curve(lrn, "X")
