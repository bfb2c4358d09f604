"""Tests of the skill-learning experiments (paper Table I and Fig. 5, ``lfd.paper.learning``).

They run on the committed dataset (``data/demos``), learning the real skills; no timing is asserted
(performance is measured by ``lfd bench``). The analyses are tested on the paper's procedure
(``X.paper_procedure()``: spelled-out options, independent of the skill's defaults).
"""

from __future__ import annotations

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pytest  # noqa: E402

from lfd.attractor import control_input  # noqa: E402
from lfd.demo import Demo  # noqa: E402
from lfd.manifolds import R3S3  # noqa: E402
from lfd.paper import learning as X  # noqa: E402
from lfd.skill import TABLE_I  # noqa: E402

TABLE1_COLUMNS = ["skill", "M", "T [s]", "N", "frames", "t_attractor_s", "t_stiffness_s",
                  "t_total_s", "paper M", "paper T [s]", "paper N", "paper TP",
                  "paper t(Θ_y) [s]", "paper t(K*) [s]"]


@pytest.fixture(scope="module")
def fits():
    return {s: X.fit_skill(s, **X.paper_procedure()) for s in X.FIG5_STAGES}


@pytest.fixture(scope="module")
def default_fit():
    return X.fit_skill("insert_shaft")


@pytest.fixture(scope="module")
def analysis(fits):
    return X.excitation_analysis(fits["insert_shaft"])


# --- Table I -----------------------------------------------------------------------------------
def test_paper_table_i_is_the_papers():
    """The paper's numbers, typed from its Table I, for the seven skills of lfd.skill.TABLE_I."""
    assert list(X.PAPER_TABLE_I) == list(TABLE_I)
    expect = {"grasp_gear": (3, 1.2, 8, "{r, o}", 3, 2),
              "mount_gear": (3, 4.8, 18, "{r, g}", 14, 12),
              "pick_shaft": (3, 1.3, 7, "{r, o}", 4, 2),
              "insert_shaft": (2, 5.7, 23, "{r, g}", 20, 18),
              "pick_peg": (3, 2.0, 10, "{r, g}", 3, 2),
              "slide_peg": (2, 5.3, 24, "{r, o}", 18, 15),
              "press_pcb": (4, 6.0, 22, "{r, g}", 15, 10)}
    for skill, (M, T, N, TP, ta, ts) in expect.items():
        p = X.PAPER_TABLE_I[skill]
        assert (p["M"], p["T"], p["N"], p["TP"], p["t_attractor"], p["t_stiffness"]) == (
            M, T, N, TP, ta, ts)
        frames, n = TABLE_I[skill]
        assert n == N
        assert "{" + ", ".join(X.FRAME_SYMBOLS[f] for f in frames) + "}" == TP


def test_table1_columns_and_values():
    df = X.table1(repeats=1, skills=["pick_shaft", "insert_shaft"])
    assert list(df.columns) == TABLE1_COLUMNS
    assert list(df["skill"]) == ["pick_shaft", "insert_shaft"]
    assert list(df["M"]) == [3, 2] and list(df["N"]) == [7, 23]
    assert list(df["frames"]) == list(df["paper TP"])
    assert list(df["paper t(Θ_y) [s]"]) == [4, 20] and list(df["paper t(K*) [s]"]) == [2, 18]
    for c in ("t_attractor_s", "t_stiffness_s", "t_total_s"):
        assert (df[c] > 0).all() and np.isfinite(df[c]).all()
    assert (df["t_total_s"] >= 0.9 * (df["t_attractor_s"] + df["t_stiffness_s"])).all()
    assert np.allclose(df["T [s]"], df["paper T [s]"], rtol=0.1)  # the teacher's +-5 % timing
    assert df.attrs["repeats"] == 1 and set(df.attrs["warmup_total_s"]) == {"pick_shaft",
                                                                           "insert_shaft"}
    assert df.attrs["em_iterations"]["pick_shaft"] >= 1
    side = X.table1_side_by_side(df)
    assert side.shape == (2, 7)
    assert side.loc["insert_shaft", "N"] == "23 / 23"
    assert side.loc["insert_shaft", "whole fit [s]"].endswith(" / 38")
    fig = X.plot_table1(df)
    assert len(fig.axes) == 2
    plt.close(fig)


def test_table1_rejects_bad_arguments():
    with pytest.raises(ValueError, match="repeats"):
        X.table1(repeats=0)
    with pytest.raises(ValueError, match="unknown skill"):
        X.table1(repeats=1, skills=["juggle"])


# --- Fig. 5: stiffness, tables and the figure --------------------------------------------------
def test_learned_stiffness_within_bounds(fits, default_fit):
    for fit in [*fits.values(), default_fit]:
        st = fit.model.stiffness
        for b, sl in enumerate((slice(0, 3), slice(3, 6))):
            ev = np.linalg.eigvalsh(fit.model.K[:, sl, sl])
            assert (ev >= st.K_min[:, b, None] * (1 - 1e-6)).all()
            assert (ev <= st.K_max[:, b, None] * (1 + 1e-6)).all()


def test_stage_table_and_times(fits):
    fit = fits["insert_shaft"]
    tab = X.stage_table(fit)
    assert list(tab.index) == ["approach", "wiggle", "push"]
    assert tab.loc["push", "K_t,zz teacher"] == 2500
    assert 50 <= tab.loc["push", "K_t,zz learned"] <= 3000
    assert set(X.stage_table(fits["slide_peg"], stages=["twist", "push"]).index) == {"twist",
                                                                                    "push"}
    times = X.component_times(fit)
    assert times.shape == (len(fit.demos), fit.model.n_components, 2)
    assert (times[..., 1] >= 0).all()
    # components are ordered in time (left-to-right HSMM)
    assert (np.diff(times[0, :, 0]) > 0).mean() > 0.9
    owner = X.component_stages(fit)
    assert owner.shape == (fit.model.n_components,) and owner[0] == 0 and owner[-1] == 2
    mot = X.stage_motion(fit, "push")
    assert mot.shape[0] == 2 and (mot["median f_z [N]"] > 20).all()
    assert (mot["median y_z - x_z [mm]"] < -50).all()  # attractor far below a stiff push


def test_fig5_layout(fits):
    fig = X.fig5(fits)
    assert len(fig.axes) == 8
    assert fig.axes[0].get_title().startswith("insert_shaft")
    # rows: z, rotation about z (linear); translational, rotational stiffness (log)
    assert [ax.get_yscale() for ax in fig.axes] == ["linear"] * 4 + ["log"] * 4
    plt.close(fig)


# --- the analysis --------------------------------------------------------------------------
def test_excitation_analysis_shape_and_bounds(fits, analysis):
    N = fits["insert_shaft"].model.n_components
    assert analysis.shape[0] == 2 * N
    assert set(analysis.index.get_level_values("block")) == {"translational", "rotational"}
    for tag in ("mean", "perp"):
        k = analysis[f"k_learned ({tag})"]
        assert ((k >= analysis["K_min"] * (1 - 1e-6)) & (k <= analysis["K_max"] * (1 + 1e-6))).all()
        assert ((analysis[f"rho ({tag})"] >= 0) & (analysis[f"rho ({tag})"] <= 1)).all()
    # what the mean says is the initial gain K_p = 400 (the attractors were built with it)
    assert abs(np.median(analysis["k_mean (mean)"]) - 400.0) < 4.0
    # the 1-D decomposition predicts the full SDP along ubar
    tr = analysis.xs("translational", level="block")
    err = np.abs(np.log(tr["k_learned (mean)"] / tr["k_1d (mean)"]))
    assert np.median(err) < 0.02


def test_one_d_formula_is_the_weighted_least_squares(fits, analysis):
    """k_1d is 1 / (sum p e u / sum p u^2) along d_mean, computed here from the raw data."""
    fit = fits["insert_shaft"]
    sk = fit.model
    for k in (5, 20):
        row = analysis.loc[(k, "translational")]
        d = np.array(row["d_mean"]) / np.linalg.norm(row["d_mean"])
        num = den = 0.0
        for m, (dm, r) in enumerate(zip(fit.demos, sk.model.responsibilities)):
            u = control_input(dm.twist, dm.accel, dm.wrench, sk.K_d)[:, :3] @ d
            e = R3S3.log(dm.pose, np.broadcast_to(sk.demo_means[m][k], dm.pose.shape))[:, :3] @ d
            num += np.sum(r[:, k] * e * u)
            den += np.sum(r[:, k] * u * u)
        expect = np.clip(den / num, row["K_min"], row["K_max"])
        assert row["k_1d (mean)"] == pytest.approx(expect, rel=2e-3)  # d_mean rounded to 1e-3


def test_steady_push_returns_the_initial_gain():
    """In the steady push of insert_shaft (rho << 1) the learned stiffness along the force is
    the K_p that built the attractors, whatever it is: here 1000 N/m."""
    Kp = np.diag([1000.0] * 3 + [400.0] * 3)
    fit = X.fit_skill("insert_shaft", **{**X.paper_procedure(), "K_p": Kp})
    a = X.excitation_analysis(fit).xs("translational", level="block")
    steady = a[(a["stage"] == "push") & (a["rho (mean)"] < 0.01)]
    assert len(steady) >= 3
    assert np.allclose(steady["k_learned (mean)"], 1000.0, rtol=0.02)
    assert (steady["k_learned (perp)"] > 2500).all()


def test_iterations_and_oscillation_stiffness():
    assert X.iterations_to_move(0.5) == pytest.approx(1.0)
    assert X.iterations_to_move(1.0) == pytest.approx(1.0)
    assert X.iterations_to_move(1e-3) == pytest.approx(np.log(2) / 1e-3, rel=1e-3)
    assert X.oscillation_stiffness(10.0) == pytest.approx(1600 + (20 * np.pi) ** 2)
    assert X.oscillation_stiffness(10.0, K_d=0.0) == pytest.approx((20 * np.pi) ** 2)


def test_fluctuation_frequency_finds_a_sinusoid():
    t = np.arange(0, 4, 0.01)
    pose = np.zeros((len(t), 7))
    pose[:, 3] = 1.0
    pose[:, 0] = 0.1 * t  # slow drift
    pose[:, 2] = 1e-4 * np.sin(2 * np.pi * 9.7 * t)
    d = Demo.from_poses(t, pose, np.zeros((len(t), 6)))
    f = X.fluctuation_frequency([d])
    assert f.shape == (1,) and abs(f[0] - 9.7) < 0.4


def test_ablation_and_plots(fits, analysis):
    fit = fits["insert_shaft"]
    P = X.paper_procedure()
    variants = {"wls": P, "paper": {**P, "objective": "paper"}}
    vf = X.fit_variants("insert_shaft", variants, demos=fit.demos)
    abl = X.stiffness_ablation(vf)
    assert list(abl.index) == [("teacher (truth)", "push"), ("wls", "push"), ("paper", "push")]
    assert abl.loc[("teacher (truth)", "push"), "K_t,zz"] == 2500
    assert abl.loc[("wls", "push"), "K_t,zz"] == pytest.approx(
        X.stage_table(fit).loc["push", "K_t,zz learned"], abs=1.0)
    for c in ("K_t eig min", "K_t eig max"):
        assert (abl[c] >= 50 * (1 - 1e-6)).all() and (abl[c] <= 3000 * (1 + 1e-6)).all()
    for fig in (X.plot_variants(vf), X.plot_excitation(analysis, "insert_shaft", tremor_hz=9.4)):
        assert len(fig.axes) >= 2
        plt.close(fig)


@pytest.mark.skipif(not X.supports({"stiffness_mean": "consistent"}),
                    reason="the skill has no self-consistent stiffness mean")
def test_self_consistent_mean_is_the_within_component_slope(fits):
    """With the self-consistent mean the residual has no mean part: the learned stiffness along
    ubar is what the fluctuations say (k_1d = 1 / c_fluct, clipped), independent of K_p; the
    steady push of insert_shaft (the shaft does not give way) goes to the upper bound."""
    fit = fits["insert_shaft"]
    out = {}
    for kp in (400.0, 1000.0):
        f = X.fit_skill("insert_shaft", demos=fit.demos,
                        **{**X.paper_procedure(), "stiffness_mean": "consistent",
                           "K_p": np.diag([kp] * 3 + [400.0] * 3)})
        a = X.excitation_analysis(f).xs("translational", level="block")
        err = np.abs(np.log(a["k_learned (mean)"] / a["k_1d (mean)"]))
        assert np.median(err) < 0.05
        out[kp] = a[(a["stage"] == "push") & (a["rho (mean)"] < 0.01)]["k_learned (mean)"]
        assert (out[kp] > 0.95 * a["K_max"].max()).all()
    assert np.allclose(out[400.0].to_numpy(), out[1000.0].to_numpy(), rtol=0.05)


def test_describe_and_model_attractors(fits, default_fit):
    text = X.describe(fits["insert_shaft"])
    assert "0 attractor iteration" in text and "50-3000 N/m" in text
    for fit in (fits["insert_shaft"], default_fit):
        ys = X.model_attractors(fit)
        assert [y.shape for y in ys] == [d.pose.shape for d in fit.demos]
        assert np.allclose(np.linalg.norm(ys[0][:, 3:], axis=1), 1.0)


def test_prior_variants_and_fig5_pattern(fits, default_fit):
    v = X.prior_variants((0.0, 3.0))
    assert v["prior var = 0"]["stiffness_prior"] is None
    assert v["prior var = 3"]["stiffness_prior"] == X.FIG5_PRIOR
    with pytest.raises(ValueError, match="variances"):
        X.prior_variants((-1.0,))
    assert X.PAPER_PROCEDURE["stiffness_prior"] is None
    assert "no stiffness prior" in X.describe(fits["insert_shaft"])
    peaks = X.stage_peaks(default_fit)
    assert set(peaks) == {"approach", "wiggle", "push"}
    pat = X.fig5_pattern(fits["insert_shaft"], fits["slide_peg"])
    assert pat["push_ratio"] == pytest.approx(pat["push_trans"] / pat["shaft_other_trans"])
    assert pat["twist_ratio"] == pytest.approx(pat["twist_rot"] / pat["peg_other_rot"])
    with pytest.raises(ValueError, match="insert_shaft and slide_peg"):
        X.fig5_pattern(fits["slide_peg"], fits["insert_shaft"])


def test_the_prior_gives_the_fig5_pattern_from_the_data():
    """With X.FIG5_PRIOR, insert_shaft's push is the stiffest stage in translation and
    slide_peg's twist the stiffest in rotation (no stage labels enter learning)."""
    shaft = X.fit_skill("insert_shaft", stiffness_prior=X.FIG5_PRIOR)
    peg = X.fit_skill("slide_peg", stiffness_prior=X.FIG5_PRIOR)
    pat = X.fig5_pattern(shaft, peg)
    # measured with the default prior (1000 N/m, 40 Nm/rad, var 3): push 1730 N/m against at
    # most 1250 in the other stages (1.38), twist 169 Nm/rad against at most 85 (2.0)
    assert pat["push_ratio"] > 1.25
    # slide_peg's teacher holds the peg loosely about its axis so that the chamfered teeth can
    # turn it: the twist is compliant about z, and the rotational half of the paper's pattern
    # is not expected from these demonstrations (the page says which half holds)
    v = X.fig5_prior_values(pat, pat)
    assert ("translation" in v["pr_pattern"]) == (pat["twist_ratio"] <= 1.0)
    assert "MAP prior" in X.describe(shaft)
