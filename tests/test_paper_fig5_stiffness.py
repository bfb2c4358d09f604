"""The values of the Fig. 5 page (lfd.paper.learning.fig5_*_values) on small synthetic tables
shaped like stage_table, excitation_analysis and stage_motion."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from lfd.paper import learning


def analysis(rows):
    """An excitation_analysis-like frame from (k, block, stage, k_learned, rho) rows."""
    frame = pd.DataFrame([{"k": k, "block": b, "stage": st, "k_learned (mean)": kl,
                           "rho (mean)": rho, "|ubar|": 30.0, "k_learned (perp)": 2000.0 + k,
                           "K max eig": 2900.0, "K min eig": 250.0 + k,
                           "k_mean (mean)": 400.0, "k_1d (mean)": kl, "k_fluct (mean)": np.inf,
                           "k_fluct (perp)": 5000.0, "at bound (perp)": True,
                           "at bound (mean)": False}
                          for k, b, st, kl, rho in rows])
    return frame.set_index(["k", "block"])


SHAFT = analysis([(0, "translational", "approach", 2900.0, 0.5),
                  (1, "translational", "push", 2500.0, 0.3),
                  (2, "translational", "push", 401.0, 0.002),
                  (3, "translational", "push", 399.0, 0.004),
                  (0, "rotational", "approach", 300.0, 0.5)])
PEG = analysis([(0, "translational", "twist", 2800.0, 0.5), (0, "rotational", "twist", 290, 0.5)])


def stage_tables():
    cols = ["K_t,zz learned", "K_t,zz teacher", "K_r,zz learned", "K_r,zz teacher"]
    ins = pd.DataFrame([[2900, 400, 300, 40], [1200, 2500, 295, 40], [2800, 400, 300, 40]],
                       index=["approach", "push", "wiggle"], columns=cols)
    peg = pd.DataFrame([[2000, 600, 290, 2], [1500, 600, 300, 40]],
                       index=["twist", "push"], columns=cols)
    return {("paper", "insert_shaft"): ins, ("paper", "slide_peg"): peg}


def test_push_components_and_the_steady_push():
    push, steady = learning.push_components(SHAFT)
    assert list(push.index) == [1, 2, 3]
    assert list(steady.index) == [2, 3]  # rho below STEADY_RHO
    assert learning.STEADY_RHO == 0.01


def test_fig5_paper_values():
    motion = {("insert_shaft", "push"): pd.DataFrame({"dz [mm]": [-1.0, -2.0],
                                                      "median f_z [N]": [30.0, 34.0],
                                                      "median y_z - x_z [mm]": [-70.0, -80.0]}),
              ("slide_peg", "twist"): pd.DataFrame({"rotation about z [deg]": [-40.0, 25.0]})}
    v = learning.fig5_paper_values(stage_tables(), {"insert_shaft": SHAFT, "slide_peg": PEG},
                                   motion)
    assert v["push_vs"] == "less" and v["ins_push_zz"] == 1200
    assert (v["onset_k"], v["onset_K"], v["onset_rho"]) == (1, 2500.0, 0.3)
    assert (v["steady_n"], v["steady_first"]) == (2, 2)
    assert (v["steady_min"], v["steady_max"]) == (399.0, 401.0)
    assert v["max_eig_min"] == 2900.0 and v["rot_min"] == 250.0
    assert (v["push_dz"], v["push_fz"], v["push_off"]) == (1.5, 32.0, 75.0)
    assert (v["twist_max"], v["twist_min"]) == (40.0, 25.0)


def test_fig5_prior_values():
    pat = {"push_trans": 3000.0, "shaft_other_trans": 1000.0, "push_ratio": 3.0,
           "twist_rot": 200.0, "peg_other_rot": 50.0, "twist_ratio": 4.0}
    v = learning.fig5_prior_values(pat, {k: 1.0 for k in pat})
    assert v["pr_push_ratio"] == 3.0 and v["pr0_twist_ratio"] == 1.0
    assert v["pr_var"] == pytest.approx(learning.FIG5_PRIOR.var_trans)
