"""Skill learning experiments: the paper's Table I and Fig. 5 (Sec. VI-B.1, "Skill Learning").

The book's pages ``table1_skills`` and ``fig5_stiffness`` call these functions; no algorithm lives
in the pages.

Table I (:func:`table1`)
    For every skill, the skill model of Sec. V-A is learned from the dataset
    (``data/demos/<skill>``) with Table I's task frames and number of components ``N``
    (:data:`lfd.skill.TABLE_I`), and the two learning times are measured: the attractor model
    ``Theta_y`` (eq. 5 + TP-HSMM EM, eq. 1) and the stiffness model ``{K_k}`` (eqs. 6-7). Median
    of ``repeats`` fits in this process, after one warm-up fit per skill (it loads the numba
    caches and compiles the cvxpy program). The paper's own numbers are in
    :data:`PAPER_TABLE_I`, typed from its Table I.

Fig. 5 (:func:`fig5`, :func:`stage_table`)
    For the last stage of insert_shaft (push) and the last stages of slide_peg (twist, push):
    the attractor model (demonstrated pose, attractor of eq. 5 and the component Gaussians, over
    time), and the optimised translational and rotational stiffness along time (through the
    most responsible component), beside the simulated teacher's true hand stiffness of the
    stage. The stage labels and the teacher's stiffness (``demo.stage``, ``demo.meta``) are
    used for the comparison only; learning never sees them.

Why learned and true stiffness differ (:func:`excitation_analysis`)
    Write ``e_t = Log_{x_t}(mu_{k,m})`` and ``u_t = K_d xd_t + xdd_t - f_t``, so that the
    residual of eq. 6 is ``e_t - S_k u_t`` with the compliance ``S_k = K_k^-1``. Project on a
    unit direction ``d`` and pool the samples of component ``k`` with the weights ``p_{t,k}``
    (all demonstrations). The 1-D weighted least-squares compliance along ``d`` is then exactly

        c = sum p e u / sum p u^2 = (1 - rho) c_mean + rho c_fluct,
        c_mean = ebar / ubar,   c_fluct = cov(e, u) / var(u),   rho = var(u) / (ubar^2 + var(u)),

    a mix of what the **mean** of the component says and what its **fluctuations** say ("how
    much x moves when u changes"), weighted by the share ``rho`` of ``u``'s second moment that
    is fluctuation. The attractor means were built with the initial gain, ``mu ~ mean of
    Exp_x(K_p^-1 u)``, so ``ebar ~ ubar / K_p`` and ``c_mean ~ 1 / K_p``: the mean only returns
    the initial gain (the data cannot tell). In a quasi-static contact, where the contact force
    is large and nearly constant (``rho << 1``), the learned stiffness along the force direction
    is therefore ``~ K_p``. Orthogonal to ``ubar`` there is no mean (``rho = 1``) and the
    fluctuations decide; against a rigid part ``x`` does not move when ``f`` changes, or moves
    *into* the part when the force rises (``c_fluct <= 0``), and the stiffness goes to its upper
    bound. In free space ``u ~ K_d xd`` mostly follows the motion and carries little about the
    hand's stiffness either.

    Self-consistent attractors (``ForcefulSkill(attractor_iterations=n)``) recompute the means
    with the learned compliance; the mean part then agrees with any compliance, and each
    iteration moves ``c`` by the factor ``(1 - rho)`` towards ``c_fluct``
    (:func:`iterations_to_move`): with ``rho ~ 1e-3`` hundreds of iterations.

Ablations (:func:`stiffness_ablation`)
    The paper's literal objective (``objective="paper"``) against weighted least squares,
    self-consistent attractors, and other initial gains ``K_p``: if the learned stiffness along
    the push follows ``K_p``, it was not learned from the data.
"""

from __future__ import annotations

import inspect
import os
import platform
import warnings
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np
import pandas as pd
from matplotlib.patches import Ellipse

from lfd import paths
from lfd.attractor import KP_DEFAULT, control_input
from lfd.demo import Demo, load_demos
from lfd.manifolds import R3S3, quat_conj, quat_log, quat_mul, tangent_diagonal
from lfd.paper.demos import DEMO_COLORS, STAGE_COLORS, velocity_psd
from lfd.paper.glue import Md
from lfd.skill import DEFAULT_PRIOR, DT, TABLE_I, ForcefulSkill, resample_demo, stiffness_report
from lfd.stiffness import StiffnessBounds, StiffnessPrior

__all__ = [
    "PAPER_TABLE_I",
    "FIG5_STAGES",
    "FRAME_SYMBOLS",
    "SkillFit",
    "demo_root",
    "fit_skill",
    "table1",
    "table1_side_by_side",
    "table1_values",
    "table1_paper_values",
    "component_stages",
    "component_times",
    "stage_table",
    "stage_motion",
    "excitation_analysis",
    "iterations_to_move",
    "fluctuation_frequency",
    "oscillation_stiffness",
    "ABLATION_VARIANTS",
    "ANALYSIS_BOUNDS",
    "PAPER_PROCEDURE",
    "FIG5_PRIOR",
    "prior_variants",
    "stage_peaks",
    "fig5_pattern",
    "paper_procedure",
    "supports",
    "describe",
    "model_attractors",
    "fit_variants",
    "stiffness_ablation",
    "plot_variants",
    "plot_table1",
    "fig5",
    "plot_excitation",
    "STEADY_RHO",
    "fig5_tables",
    "push_components",
    "fig5_paper_values",
    "fig5_consistent_values",
    "fig5_excitation_values",
    "fig5_ablation_values",
    "prior_sweep",
    "fig5_prior_values",
    "plot_prior_excitation",
]

#: Paper Table I, typed from the paper: M, T [s], N, task parameters (r: robot, g: global,
#: o: object frame) and the training times t(Theta_y) | t(K*) [s] on an 8-core Xeon.
PAPER_TABLE_I: dict[str, dict] = {
    "grasp_gear": {"M": 3, "T": 1.2, "N": 8, "TP": "{r, o}", "t_attractor": 3, "t_stiffness": 2},
    "mount_gear": {"M": 3, "T": 4.8, "N": 18, "TP": "{r, g}", "t_attractor": 14,
                   "t_stiffness": 12},
    "pick_shaft": {"M": 3, "T": 1.3, "N": 7, "TP": "{r, o}", "t_attractor": 4, "t_stiffness": 2},
    "insert_shaft": {"M": 2, "T": 5.7, "N": 23, "TP": "{r, g}", "t_attractor": 20,
                     "t_stiffness": 18},
    "pick_peg": {"M": 3, "T": 2.0, "N": 10, "TP": "{r, g}", "t_attractor": 3, "t_stiffness": 2},
    "slide_peg": {"M": 2, "T": 5.3, "N": 24, "TP": "{r, o}", "t_attractor": 18,
                  "t_stiffness": 15},
    "press_pcb": {"M": 4, "T": 6.0, "N": 22, "TP": "{r, g}", "t_attractor": 15,
                  "t_stiffness": 10},
}

#: The stages shown in Fig. 5: "the last stage of push-shaft skill (left) and twist peg (right)".
#: Our slide_peg ends with a short push after the twist (the paper's stages: attaching, sliding,
#: twisting, pushing), so both of its last stages are shown.
FIG5_STAGES: dict[str, tuple[str, ...]] = {"insert_shaft": ("push",),
                                          "slide_peg": ("twist", "push")}

#: The paper's symbols of the task frames (Table I): robot, global, object.
FRAME_SYMBOLS = {"robot": "r", "global": "g", "object": "o"}

BLOCKS = (("translational", slice(0, 3), "N/m"), ("rotational", slice(3, 6), "Nm/rad"))


# ---------------------------------------------------------------------------------------------
# Data and fitting
# ---------------------------------------------------------------------------------------------
def demo_root(root: str | os.PathLike | None = None) -> Path:
    """The dataset root: ``root`` if given, else :func:`lfd.paths.demo_root` (``$LFD_DEMO_ROOT``,
    or ``data/demos`` of the working directory, or of the repository that holds ``lfd``, where
    the book's pages, executed in ``book/``, find it)."""
    return paths.demo_root() if root is None else Path(root)


@dataclass
class SkillFit:
    """A skill model learned from a dataset, with the (resampled) demonstrations it saw."""

    skill: str
    model: ForcefulSkill
    demos: list[Demo]
    options: dict = field(default_factory=dict)


def fit_skill(skill: str, demos: Sequence[Demo] | None = None, *,
              root: str | os.PathLike | None = None, **options) -> SkillFit:
    """Learn ``skill`` (Table I's frames and ``N`` unless ``options`` override them) from
    ``demos`` or from ``<root>/<skill>``. Warnings of the fit (e.g. the TP-HSMM's) are passed on."""
    if demos is None:
        demos = load_demos(demo_root(root) / skill)
    demos = [resample_demo(d, DT) for d in demos]
    model = ForcefulSkill.for_skill(skill, **options).fit(demos)
    return SkillFit(skill, model, demos, dict(options))


def _mean_duration(demos: Sequence[Demo]) -> float:
    return float(np.mean([d.t[-1] - d.t[0] for d in demos]))


# ---------------------------------------------------------------------------------------------
# Table I
# ---------------------------------------------------------------------------------------------
def table1(repeats: int = 3, *, root: str | os.PathLike | None = None,
           skills: Sequence[str] | None = None, options: Mapping | None = None):
    """Paper Table I re-measured: one row per skill (pandas DataFrame indexed by position).

    Columns: ``skill``, ``M``, ``T [s]`` (mean demonstration duration), ``N``, ``frames``;
    ``t_attractor_s``, ``t_stiffness_s``, ``t_total_s``: median over ``repeats`` fits of
    :attr:`ForcefulSkill.learn_times` (attractor model = eq. 5 + TP-HSMM EM; stiffness = the
    SDPs of eqs. 6-7; total = the whole :meth:`ForcefulSkill.fit`), after one warm-up fit per
    skill; then the paper's numbers, labelled ``paper ...``: ``paper M``, ``paper T [s]``,
    ``paper N``, ``paper TP``, ``paper t(Θ_y) [s]``, ``paper t(K*) [s]``.

    ``options``: :class:`ForcefulSkill` options for every fit (default none: the library's
    defaults; e.g. :func:`paper_procedure`). ``df.attrs`` records ``repeats``, ``procedure``
    (:func:`describe` of the fits), the warm-up fit times (``warmup_total_s`` per skill; the
    first skill's includes loading the numba caches of a fresh process), the per-repeat totals
    (``total_s_all``), per skill the EM iterations of the last fit (``em_iterations``) and the
    median time of one component's SDP solve (``sdp_ms_per_component``), the 1-minute load
    average of the machine before and after (``loadavg_1min``: on a shared machine other work
    slows the fits down), the CPU count and the platform.
    """
    if int(repeats) != repeats or repeats < 1:
        raise ValueError(f"repeats must be a positive integer, got {repeats!r}")
    skills = list(TABLE_I) if skills is None else list(skills)
    options = dict(options or {})
    base = demo_root(root)
    load_before = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    rows, warm, allt, em_iter, sdp_ms = [], {}, {}, {}, {}
    for skill in skills:
        if skill not in TABLE_I:
            raise ValueError(f"unknown skill {skill!r}; Table I has {', '.join(TABLE_I)}")
        demos = [resample_demo(d, DT) for d in load_demos(base / skill)]
        frames, n = TABLE_I[skill]
        times = []
        for r in range(int(repeats) + 1):
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")  # the same fit each time; reported by the book
                model = ForcefulSkill.for_skill(skill, **options).fit(demos)
            lt = model.learn_times
            if r == 0:
                warm[skill] = lt.total
            else:
                times.append((lt.attractor, lt.stiffness, lt.total))
        t = np.median(np.array(times), axis=0)
        allt[skill] = [x[2] for x in times]
        em_iter[skill] = int(model.model.n_iter)
        sdp_ms[skill] = 1e3 * float(np.median(model.stiffness.solve_time))
        p = PAPER_TABLE_I[skill]
        rows.append({
            "skill": skill,
            "M": len(demos),
            "T [s]": round(_mean_duration(demos), 2),
            "N": n,
            "frames": "{" + ", ".join(FRAME_SYMBOLS.get(f, f) for f in frames) + "}",
            "t_attractor_s": float(t[0]),
            "t_stiffness_s": float(t[1]),
            "t_total_s": float(t[2]),
            "paper M": p["M"],
            "paper T [s]": p["T"],
            "paper N": p["N"],
            "paper TP": p["TP"],
            "paper t(Θ_y) [s]": p["t_attractor"],
            "paper t(K*) [s]": p["t_stiffness"],
        })
    df = pd.DataFrame(rows)
    df.attrs.update({"repeats": int(repeats), "procedure": describe(model),
                     "warmup_total_s": warm, "total_s_all": allt,
                     "em_iterations": em_iter, "sdp_ms_per_component": sdp_ms,
                     "loadavg_1min": (load_before, os.getloadavg()[0]
                                      if hasattr(os, "getloadavg") else float("nan")),
                     "cpu_count": os.cpu_count(), "platform": platform.platform(),
                     "processor": platform.processor() or platform.machine()})
    return df


def table1_side_by_side(df):
    """The DataFrame of :func:`table1` in the layout of the paper's Table I, each cell
    ``"ours / paper"`` (strings), indexed by skill; our times in seconds to the millisecond.
    The last column is our whole fit against the sum of the paper's two times."""
    def t(v):
        return f"{v:.3f}"

    rows = {}
    for _, r in df.iterrows():
        rows[r["skill"]] = {
            "M": f"{r['M']} / {r['paper M']}",
            "T [s]": f"{r['T [s]']:.2f} / {r['paper T [s]']:g}",
            "N": f"{r['N']} / {r['paper N']}",
            "TP": f"{r['frames'].replace(' ', '')} / {r['paper TP'].replace(' ', '')}",
            "t(Θ_y) [s]": f"{t(r['t_attractor_s'])} / {r['paper t(Θ_y) [s]']:g}",
            "t(K*) [s]": f"{t(r['t_stiffness_s'])} / {r['paper t(K*) [s]']:g}",
            "whole fit [s]": f"{t(r['t_total_s'])} / "
                             f"{r['paper t(Θ_y) [s]'] + r['paper t(K*) [s]']:g}",
        }
    out = pd.DataFrame.from_dict(rows, orient="index")
    out.index.name = "skill (ours / paper)"
    return out


# ---------------------------------------------------------------------------------------------
# Components, stages and times (the stage labels are used for evaluation only)
# ---------------------------------------------------------------------------------------------
def table1_values(df) -> dict:
    """Every value the *Table I* page glues into its text from :func:`table1` (``df``, lfd's
    default): our whole-fit times, the paper's, the speed-up of the two models' sum, the
    attractor model's share of the time, the largest difference of the demonstrations'
    duration ``T`` from the paper's, the cold first fit, and how many skills have Table I's
    ``M``, ``N`` and frames. Numbers are plain values, names :class:`lfd.paper.glue.Md`."""
    tot_ours = df["t_total_s"]
    tot_paper = df["paper t(Θ_y) [s]"] + df["paper t(K*) [s]"]
    speedup = tot_paper / (df["t_attractor_s"] + df["t_stiffness_s"])
    share_ours = df["t_attractor_s"] / (df["t_attractor_s"] + df["t_stiffness_s"])
    share_paper = df["paper t(Θ_y) [s]"] / tot_paper
    dT = (df["T [s]"] - df["paper T [s]"]) / df["paper T [s]"]
    first = df["skill"].iloc[0]
    return {
        "mean_total": tot_ours.mean(), "max_total": tot_ours.max(),
        "max_total_skill": Md(df.loc[tot_ours.idxmax(), "skill"]), "min_total": tot_ours.min(),
        "paper_mean_attr": df["paper t(Θ_y) [s]"].mean(),
        "paper_mean_stiff": df["paper t(K*) [s]"].mean(), "paper_mean_total": tot_paper.mean(),
        "speedup_min": speedup.min(), "speedup_max": speedup.max(),
        "speedup_median": speedup.median(),
        "share_ours_min": 100 * share_ours.min(), "share_ours_max": 100 * share_ours.max(),
        "share_paper_min": 100 * share_paper.min(), "share_paper_max": 100 * share_paper.max(),
        "dT_max": 100 * dT.abs().max(), "dT_skill": Md(df.loc[dT.abs().idxmax(), "skill"]),
        "warm_first": df.attrs["warmup_total_s"][first], "first_skill": Md(first),
        "ncpu": int(df.attrs["cpu_count"]),
        "n_match": int(((df["M"] == df["paper M"]) & (df["N"] == df["paper N"])
                        & (df["frames"] == df["paper TP"])).sum()),
    }


def table1_paper_values(df, dfp) -> dict:
    """The *Table I* page's values of the paper's procedure (``dfp``, :func:`table1` with
    :func:`paper_procedure`) beside lfd's default (``df``): its speed-up over the paper's
    times, its whole-fit times, the attractor model's share and what the default's extra
    passes cost (median ratio of the whole fits)."""
    tot_paper = df["paper t(Θ_y) [s]"] + df["paper t(K*) [s]"]
    sp = tot_paper.to_numpy() / (dfp["t_attractor_s"] + dfp["t_stiffness_s"]).to_numpy()
    share_p = dfp["t_attractor_s"] / (dfp["t_attractor_s"] + dfp["t_stiffness_s"])
    return {"p_speedup_min": sp.min(), "p_speedup_max": sp.max(),
            "p_speedup_median": np.median(sp), "p_mean_total": dfp["t_total_s"].mean(),
            "p_max_total": dfp["t_total_s"].max(), "p_share_min": 100 * share_p.min(),
            "p_share_max": 100 * share_p.max(),
            "default_over_paper": np.median(df["t_total_s"].to_numpy()
                                            / dfp["t_total_s"].to_numpy())}


def _stage_names(demos: Sequence[Demo]) -> list[str]:
    names = demos[0].meta.get("stage_names")
    if not names or any(d.stage is None for d in demos):
        raise ValueError("the demonstrations carry no stage labels (needed for the comparison)")
    return list(names)


def component_stages(fit: SkillFit) -> np.ndarray:
    """For each component, the index of the teacher's stage that holds most of its
    responsibility mass (all demonstrations); the same rule as :func:`stiffness_report`."""
    names = _stage_names(fit.demos)
    resp = fit.model.model.responsibilities
    mass = np.zeros((fit.model.n_components, len(names)))
    for r, d in zip(resp, fit.demos, strict=True):
        for s in range(len(names)):
            mass[:, s] += r[d.stage == s].sum(axis=0)
    return mass.argmax(axis=1)


def _stage_start(demo: Demo, stage: int) -> float:
    rows = np.flatnonzero(demo.stage == stage)
    if rows.size == 0:
        raise ValueError(f"stage {stage} does not occur in the demonstration")
    return float(demo.t[rows[0]])


def component_times(fit: SkillFit, ref_stage: str | None = None) -> np.ndarray:
    """Responsibility-weighted mean and standard deviation of time of each component in each
    demonstration, ``(M, N, 2)`` [s]; relative to the start of ``ref_stage`` (a teacher stage
    name) in that demonstration if given, else to the demonstration's start."""
    names = _stage_names(fit.demos) if ref_stage is not None else None
    out = np.zeros((len(fit.demos), fit.model.n_components, 2))
    for m, (r, d) in enumerate(zip(fit.model.model.responsibilities, fit.demos, strict=True)):
        t0 = d.t[0] if ref_stage is None else _stage_start(d, names.index(ref_stage))
        t = d.t - t0
        w = r / np.maximum(r.sum(axis=0, keepdims=True), 1e-300)
        mean = t @ w
        var = ((t[:, None] - mean[None]) ** 2 * w).sum(axis=0)
        out[m, :, 0] = mean
        out[m, :, 1] = np.sqrt(var)
    return out


def _teacher_stage(demos: Sequence[Demo], s: int) -> tuple[np.ndarray, np.ndarray]:
    """The teacher's world-frame (K_trans, K_rot) of stage ``s``, mean over demonstrations."""
    truth = [st for d in demos for st in d.meta["teacher"]["stages"] if st["index"] == s]
    return (np.mean([np.array(st["K_trans"]) for st in truth], axis=0),
            np.mean([np.array(st["K_rot"]) for st in truth], axis=0))


def _fmt(v, digits=0):
    return " / ".join(f"{x:.{digits}f}" for x in v)


def stage_table(fit: SkillFit, stages: Sequence[str] | None = None):
    """Learned vs. teacher stiffness per stage (from :func:`lfd.skill.stiffness_report`), a
    DataFrame indexed by stage: components, eigenvalues (ascending) of the translational and
    rotational blocks, the ``zz`` entries (world z: the push and twist axis), and the relative
    Frobenius errors. ``stages``: names to keep (default all)."""
    rep = stiffness_report(fit.model, fit.demos)
    rows = []
    for r in rep:
        if stages is not None and r["stage"] not in stages:
            continue
        row = {"stage": r["stage"], "components": ", ".join(map(str, r["components"])) or "-"}
        for key, unit, short in (("trans", "N/m", "K_t"), ("rot", "Nm/rad", "K_r")):
            dig = 0 if key == "trans" else 1
            row[f"{short} eig teacher [{unit}]"] = _fmt(r[f"eig_{key}_true"], dig)
            learned = r.get(f"eig_{key}_learned")
            row[f"{short} eig learned [{unit}]"] = _fmt(learned, dig) if learned else "-"
            row[f"{short},zz teacher"] = round(np.array(r[f"K_{key}_true"])[2, 2], dig)
            row[f"{short},zz learned"] = (round(np.array(r[f"K_{key}_learned"])[2, 2], dig)
                                          if learned else np.nan)
            row[f"rel. err {key}"] = round(r.get(f"rel_err_{key}", np.nan), 2)
        rows.append(row)
    return pd.DataFrame(rows).set_index("stage")


def stage_motion(fit: SkillFit, stage: str):
    """What each demonstration does in ``stage`` (a teacher stage name): duration, the change of
    z [mm] and of the rotation about world z [deg] from the stage's first to its last sample,
    the median measured ``f_z`` [N], and the attractor's median offset ``y_z - x_z`` [mm]
    (the attractors the model was fitted to, :func:`model_attractors`). A DataFrame indexed by
    demonstration."""
    names = _stage_names(fit.demos)
    s = names.index(stage)
    ys = model_attractors(fit)
    rows = []
    for m, d in enumerate(fit.demos):
        i = np.flatnonzero(d.stage == s)
        if i.size == 0:
            raise ValueError(f"demo {m} has no stage {stage!r}")
        y = ys[m][i]
        rows.append({"demo": m, "duration [s]": float(d.t[i[-1]] - d.t[i[0]]),
                     "dz [mm]": 1e3 * float(d.pose[i[-1], 2] - d.pose[i[0], 2]),
                     "rotation about z [deg]": float(np.degrees(
                         _yaw(d.pose[i[-1], 3:], d.pose[i[0], 3:]))),
                     "median f_z [N]": float(np.median(d.wrench[i, 2])),
                     "median y_z - x_z [mm]": 1e3 * float(np.median(y[:, 2] - d.pose[i, 2]))})
    return pd.DataFrame(rows).set_index("demo")


# ---------------------------------------------------------------------------------------------
# Why learned and true stiffness differ
# ---------------------------------------------------------------------------------------------
def _inv_or_inf(c: float) -> float:
    return 1.0 / c if c > 0 else np.inf


def _stiffness_mean(sk: ForcefulSkill) -> str:
    """Which component mean the skill's residual of eq. 6 uses: ``"model"`` (the attractor
    model's global mean, the paper) or ``"consistent"`` (the mean the candidate stiffness itself
    produces, :mod:`lfd.skill`); skills without the option use the model's."""
    return getattr(sk, "stiffness_mean", "model")


def excitation_analysis(fit: SkillFit, bound_tol: float = 0.05):
    """Per component and block, what the residual of eq. 6 can tell about the stiffness.

    Directions: ``d_mean`` = the unit direction of the component's mean control input ``ubar``
    (in a quasi-static contact the contact force direction, in free motion the direction of
    motion); ``d_perp`` = the direction of largest fluctuation of ``u`` orthogonal to it. Along
    each, with the moments of ``e = Log_x(mu_{k,m})`` and ``u`` split into the means of each
    demonstration and the fluctuations within it (weights ``p_{t,k}``; module docstring):

    * ``rho``: the fluctuation share of ``u``'s second moment;
    * ``k_mean = 1 / c_mean``: what the means say (~ ``K_p``: the attractors were built with it);
    * ``k_fluct = 1 / c_fluct``: what the fluctuations within the demonstrations say, the slope
      of ``-x`` against ``u``; ``inf`` when ``c_fluct <= 0`` (x does not give way, or moves into
      the part, when the force rises);
    * ``k_1d``: the 1-D least-squares stiffness of the skill's own residual, clipped to the
      bounds: ``1 / ((1 - rho) c_mean + rho c_fluct)`` with the model's mean (the paper), or
      ``1 / c_fluct`` with the self-consistent mean (``stiffness_mean="consistent"``, whose
      residual ``Log_x(xbar) - S (u - ubar)`` has no mean part);
    * ``k_learned = 1 / (d^T S_k d)`` from the optimised SDP (eq. 7), and ``k_teacher``, the
      teacher's ``d^T K_true d`` of the component's stage (evaluation only).

    Also: ``|ubar|`` [N or Nm], ``sd u`` and ``sd x`` along ``d_mean`` within the demonstrations
    [N or Nm; mm or mrad], the learned eigenvalues (min, max), the bounds, and whether the
    learned stiffness along ``d`` is within ``bound_tol`` (relative) of a bound. A DataFrame
    with one row per (component, block), indexed by ``k`` and ``block``.
    """
    sk = fit.model
    if sk.stiffness is None:
        raise ValueError("excitation_analysis: the skill has no learned stiffness")
    consistent = _stiffness_mean(sk) == "consistent"
    names = _stage_names(fit.demos)
    owner = component_stages(fit)
    times = component_times(fit)
    resp = sk.model.responsibilities
    N = sk.n_components
    # per demonstration: weighted means; pooled: means' and within-demonstration moments
    W = np.zeros(N)
    U = np.zeros((N, 6))
    UU_mean = np.zeros((N, 6, 6))  # sum_m W_m ubar_m ubar_m^T
    EU_mean = np.zeros((N, 6, 6))  # sum_m W_m ebar_m ubar_m^T
    Cu = np.zeros((N, 6, 6))  # sum_m W_m cov_m(u, u)
    Ce = np.zeros((N, 6, 6))
    Ceu = np.zeros((N, 6, 6))
    for m, (d, r) in enumerate(zip(fit.demos, resp, strict=True)):
        u = control_input(d.twist, d.accel, d.wrench, sk.K_d)
        e = R3S3.log(d.pose[:, None, :], sk.demo_means[m][None, :, :])  # (T, N, 6)
        w = r.sum(axis=0)
        wn = r / np.maximum(w, 1e-300)
        ub = wn.T @ u  # (N, 6)
        eb = np.einsum("tk,tki->ki", wn, e)
        du = u[:, None, :] - ub[None]  # (T, N, 6)
        de = e - eb[None]
        W += w
        U += w[:, None] * ub
        UU_mean += w[:, None, None] * ub[:, :, None] * ub[:, None, :]
        EU_mean += w[:, None, None] * eb[:, :, None] * ub[:, None, :]
        Cu += np.einsum("tk,tki,tkj->kij", r, du, du)
        Ce += np.einsum("tk,tki,tkj->kij", r, de, de)
        Ceu += np.einsum("tk,tki,tkj->kij", r, de, du)
    ubar = U / W[:, None]
    UU_mean, EU_mean = UU_mean / W[:, None, None], EU_mean / W[:, None, None]
    Cu, Ce, Ceu = Cu / W[:, None, None], Ce / W[:, None, None], Ceu / W[:, None, None]
    st = sk.stiffness
    rows = []
    for k in range(N):
        Ktrue = _teacher_stage(fit.demos, int(owner[k]))
        for b, (kind, sl, unit) in enumerate(BLOCKS):
            ub = ubar[k, sl]
            mm, em = UU_mean[k, sl, sl], EU_mean[k, sl, sl]
            cu, ce, ceu = Cu[k, sl, sl], Ce[k, sl, sl], Ceu[k, sl, sl]
            S = st.S[k, sl, sl]
            lo, hi = st.K_min[k, b], st.K_max[k, b]
            nu = float(np.linalg.norm(ub))
            d_mean = ub / nu if nu > 0 else np.linalg.eigh(cu)[1][:, -1]
            P = np.eye(3) - np.outer(d_mean, d_mean)
            d_perp = np.linalg.eigh(P @ cu @ P)[1][:, -1]
            row = {"k": k, "block": kind, "stage": names[owner[k]],
                   "t_mean [s]": float(times[:, k, 0].mean()), "weight": float(st.weight[k]),
                   "|ubar|": nu, "sd u (d_mean)": float(np.sqrt(max(d_mean @ cu @ d_mean, 0))),
                   "sd x (d_mean)": 1e3 * float(np.sqrt(max(d_mean @ ce @ d_mean, 0))),
                   "d_mean": np.round(d_mean, 3).tolist(), "unit": unit}
            for tag, dv in (("mean", d_mean), ("perp", d_perp)):
                um2, emu = float(dv @ mm @ dv), float(dv @ em @ dv)
                var_u, cov = float(dv @ cu @ dv), float(dv @ ceu @ dv)
                second = um2 + var_u
                rho = var_u / second if second > 0 else 1.0
                c_mean = emu / um2 if um2 > 1e-12 * max(nu * nu, 1e-300) else np.nan
                c_fluct = cov / var_u if var_u > 0 else np.nan
                c_1d = c_fluct if consistent else ((emu + cov) / second if second > 0 else np.nan)
                k_1d = hi if not c_1d > 1.0 / hi else float(np.clip(1.0 / c_1d, lo, hi))
                k_learned = 1.0 / float(dv @ S @ dv)
                row.update({
                    f"rho ({tag})": rho,
                    f"k_mean ({tag})": _inv_or_inf(c_mean) if np.isfinite(c_mean) else np.nan,
                    f"k_fluct ({tag})": _inv_or_inf(c_fluct) if np.isfinite(c_fluct) else np.nan,
                    f"k_1d ({tag})": k_1d,
                    f"k_learned ({tag})": k_learned,
                    f"k_teacher ({tag})": float(dv @ Ktrue[b] @ dv),
                    f"at bound ({tag})": bool(k_learned >= hi * (1 - bound_tol)
                                              or k_learned <= lo * (1 + bound_tol)),
                })
            ev = np.linalg.eigvalsh(st.K[k, sl, sl])
            row.update({"K min eig": float(ev[0]), "K max eig": float(ev[-1]),
                        "K_min": float(lo), "K_max": float(hi)})
            rows.append(row)
    return pd.DataFrame(rows).set_index(["k", "block"])


def iterations_to_move(rho: float | np.ndarray, fraction: float = 0.5) -> np.ndarray:
    """Self-consistent attractor iterations needed to move the compliance along a direction a
    ``fraction`` of the way from ``c_mean`` to ``c_fluct``: each iteration keeps ``(1 - rho)``
    of the distance (module docstring), so ``n = log(1 - fraction) / log(1 - rho)``."""
    rho = np.clip(np.asarray(rho, dtype=float), 1e-300, 1.0)
    with np.errstate(divide="ignore"):
        return np.where(rho >= 1.0, 1.0, np.log1p(-fraction) / np.log1p(-rho))


# ---------------------------------------------------------------------------------------------
# The tremor's signature
# ---------------------------------------------------------------------------------------------
def fluctuation_frequency(demos: Sequence[Demo], band: tuple[float, float] = (3.0, 20.0),
                          nperseg: int = 256) -> np.ndarray:
    """Frequency [Hz] of the strongest fast fluctuation of each demonstration, from the data
    only: the peak in ``band`` of the Welch spectrum of the high-passed TCP velocity
    (:func:`lfd.paper.demos.velocity_psd`; resolution ``1 / (nperseg dt)``, 0.39 Hz here)."""
    out = []
    for d in demos:
        f, P = velocity_psd(d, nperseg=nperseg)
        sel = (f >= band[0]) & (f <= band[1])
        if not sel.any():
            raise ValueError(f"no spectral line in {band} Hz (sampling {1 / d.dt:g} Hz)")
        out.append(float(f[sel][np.argmax(P[sel])]))
    return np.array(out)


def oscillation_stiffness(f_hz: float | np.ndarray, K_d: float = 40.0) -> np.ndarray:
    """The stiffness that the fluctuation part of eq. 6 reads from a sinusoidal oscillation of
    frequency ``f_hz`` with the virtual unit mass of eq. 5: ``K_d^2 + (2 pi f)^2``.

    For ``x = A sin(w t)`` about the component's mean, ``u = K_d xd + xdd`` gives
    ``cov(e, u) = w^2 var(x)`` and ``var(u) = (K_d^2 w^2 + w^4) var(x)`` (``e = mu - x``;
    velocity and position are uncorrelated), so ``c_fluct = 1 / (K_d^2 + w^2)``. The 8-12 Hz
    physiological tremor thus reads as 4100-7300 N/m (Nm/rad for the unit inertia): above both
    upper bounds."""
    w = 2 * np.pi * np.asarray(f_hz, dtype=float)
    return K_d**2 + w**2


# ---------------------------------------------------------------------------------------------
# Ablations
# ---------------------------------------------------------------------------------------------
def _kp(trans: float = KP_DEFAULT, rot: float = KP_DEFAULT) -> np.ndarray:
    return np.diag(tangent_diagonal(trans, rot))


#: Stiffness bounds of the analysis variants: the :class:`lfd.stiffness.StiffnessBounds`
#: defaults, 50-3000 N/m and 5-300 Nm/rad, wide enough to hold every stiffness of the teacher
#: (the skill's execution default may be narrower, see :data:`lfd.skill`).
ANALYSIS_BOUNDS = StiffnessBounds()

#: The paper's procedure (Sec. V-A): attractors with the initial gains, one pass, the residual
#: of eq. 6 with the attractor model's mean, least squares (the well-posed reading of eq. 7).
PAPER_PROCEDURE: dict = {"stiffness_mean": "model", "attractor_iterations": 0,
                         "objective": "wls", "bounds": ANALYSIS_BOUNDS, "stiffness_prior": None,
                         "rotation_input": "eq5", "residual_cap": None}

#: The MAP prior of the stiffness shown in Fig. 5 (:class:`lfd.stiffness.StiffnessPrior`): the
#: skills' default, :data:`lfd.skill.DEFAULT_PRIOR` (towards 1000 N/m and 40 Nm/rad, as strong
#: as inputs varying by sqrt(3) N (Nm) RMS).
FIG5_PRIOR: StiffnessPrior = DEFAULT_PRIOR


def _skill_options() -> set[str]:
    """Keyword options that :class:`ForcefulSkill` itself takes (not the TP-HSMM's)."""
    sig = inspect.signature(ForcefulSkill.__init__)
    return {n for n, p in sig.parameters.items()
            if p.kind in (p.KEYWORD_ONLY, p.POSITIONAL_OR_KEYWORD) and n != "self"}


def supports(options: Mapping) -> bool:
    """Whether this :class:`ForcefulSkill` has every option of ``options``."""
    return set(options) <= _skill_options()


def paper_procedure() -> dict:
    """:data:`PAPER_PROCEDURE` restricted to the options the skill has (a skill without
    ``stiffness_mean`` always uses the model's mean)."""
    have = _skill_options()
    return {k: v for k, v in PAPER_PROCEDURE.items() if k in have}


def _variants() -> dict[str, dict]:
    P = paper_procedure()
    return {
        "lfd default": {},
        "lfd without the prior": {"stiffness_prior": None},
        "paper: model mean, 1 pass": dict(P),
        "paper objective ||sum eps|| (eq. 7 literally)": {**P, "objective": "paper"},
        "model mean, 1 attractor iteration": {**P, "attractor_iterations": 1},
        "model mean, 5 attractor iterations": {**P, "attractor_iterations": 5},
        "self-consistent mean, 1 pass": {**P, "stiffness_mean": "consistent"},
        "model mean, K_p = 150 N/m": {**P, "K_p": _kp(150.0)},
        "model mean, K_p = 1000 N/m": {**P, "K_p": _kp(1000.0)},
        "model mean, K_p,rot = 20 Nm/rad": {**P, "K_p": _kp(KP_DEFAULT, 20.0)},
        "self-consistent mean, K_p = 1000 N/m": {**P, "stiffness_mean": "consistent",
                                                 "K_p": _kp(1000.0)},
    }


#: Variants of the stiffness learning: name -> ForcefulSkill options (all but "lfd default"
#: spell out every option of the paper's procedure, so that they do not depend on the skill's
#: defaults). Variants whose options the skill does not have are skipped by fit_variants.
ABLATION_VARIANTS: dict[str, dict] = _variants()


def fit_variants(skill: str, variants: Mapping[str, dict] | None = None, *,
                 demos: Sequence[Demo] | None = None,
                 root: str | os.PathLike | None = None) -> dict[str, SkillFit]:
    """``skill`` learned once per variant (name -> ForcefulSkill options; default
    :data:`ABLATION_VARIANTS`) from the same demonstrations; variants with options the skill
    does not have (:func:`supports`) are left out."""
    if demos is None:
        demos = load_demos(demo_root(root) / skill)
    demos = [resample_demo(d, DT) for d in demos]
    variants = ABLATION_VARIANTS if variants is None else variants
    out = {}
    for name, opts in variants.items():
        if not supports(opts):
            continue
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # recorded in model.fit_warnings
            out[name] = fit_skill(skill, demos, **opts)
    return out


def prior_variants(variances: Sequence[float] = (0.0, 0.3, 1.0, 3.0, 10.0)) -> dict[str, dict]:
    """Variants of the lfd learning that differ only in the MAP prior's strength ``var`` (N^2
    and Nm^2, :class:`lfd.stiffness.StiffnessPrior`; ``0``: no prior), for
    :func:`fit_variants`."""
    out = {}
    for v in variances:
        if not (np.isfinite(v) and v >= 0):
            raise ValueError(f"prior_variants: variances must be finite and >= 0, got {v!r}")
        out[f"prior var = {v:g}"] = {"stiffness_prior": None if v == 0 else StiffnessPrior(
            FIG5_PRIOR.K_trans, FIG5_PRIOR.K_rot, float(v), float(v))}
    return out


def stage_peaks(fit: SkillFit) -> dict[str, tuple[float, float]]:
    """Per teacher stage, the largest eigenvalue of the learned translational and rotational
    stiffness (N/m, Nm/rad; responsibility-weighted over the stage's components, as in
    :func:`lfd.skill.stiffness_report`); NaN for a stage no component represents."""
    out = {}
    for r in stiffness_report(fit.model, fit.demos):
        if "eig_trans_learned" in r:
            out[r["stage"]] = (float(r["eig_trans_learned"][-1]), float(r["eig_rot_learned"][-1]))
        else:
            out[r["stage"]] = (np.nan, np.nan)
    return out


def fig5_pattern(shaft: SkillFit, peg: SkillFit) -> dict[str, float]:
    """The paper's Fig. 5 claim in numbers: insert_shaft's push has the highest translational
    stiffness, slide_peg's twist the highest rotational one. Returns the peak of the claimed
    stage (``push_trans``, ``twist_rot``), the highest peak among the other stages
    (``shaft_other_trans``, ``peg_other_rot``) and their ratios (> 1: the pattern holds)."""
    if shaft.skill != "insert_shaft" or peg.skill != "slide_peg":
        raise ValueError("fig5_pattern: expected fits of insert_shaft and slide_peg, got "
                         f"{shaft.skill} and {peg.skill}")
    ps, pp = stage_peaks(shaft), stage_peaks(peg)
    push = ps["push"][0]
    other_t = max(v[0] for k, v in ps.items() if k != "push")
    twist = pp["twist"][1]
    other_r = max(v[1] for k, v in pp.items() if k != "twist")
    return {"push_trans": push, "shaft_other_trans": other_t, "push_ratio": push / other_t,
            "twist_rot": twist, "peg_other_rot": other_r, "twist_ratio": twist / other_r}


def describe(fit: SkillFit | ForcefulSkill) -> str:
    """The stiffness-learning options of a skill in one line (mean, iterations, objective,
    bounds, K_p)."""
    sk = fit.model if isinstance(fit, SkillFit) else fit
    b = sk.bounds
    return (f"{_stiffness_mean(sk)} mean, {sk.attractor_iterations} attractor iteration(s), "
            f"objective {sk.objective}, bounds {float(np.min(b.trans_min)):g}-"
            f"{float(np.max(b.trans_max)):g} N/m and {float(np.min(b.rot_min)):g}-"
            f"{float(np.max(b.rot_max)):g} Nm/rad, K_p = {sk.K_p[0, 0]:g} N/m, "
            f"{sk.K_p[5, 5]:g} Nm/rad, {_prior_text(sk)}")


def _prior_text(sk: ForcefulSkill) -> str:
    pr = getattr(sk, "stiffness_prior", None)
    if pr is None:
        return "no stiffness prior"
    return (f"MAP prior towards {pr.K_trans:g} N/m and {pr.K_rot:g} Nm/rad with var "
            f"{pr.var_trans:g} N^2, {pr.var_rot:g} Nm^2")


def stiffness_ablation(fits: Mapping[str, SkillFit], stages: Sequence[str] | None = None):
    """Learned stiffness of ``stages`` (default :data:`FIG5_STAGES` of the fits' skill) for each
    variant of ``fits`` (:func:`fit_variants`), beside the teacher's: a DataFrame indexed by
    (variant, stage) with the translational and rotational eigenvalues (min, max) and ``zz``
    entries (responsibility-weighted over the stage's components, as in
    :func:`lfd.skill.stiffness_report`) and each fit's learning time."""
    fits = dict(fits)
    if not fits:
        raise ValueError("stiffness_ablation: no fits given")
    skill = next(iter(fits.values())).skill
    stages = FIG5_STAGES.get(skill) if stages is None else tuple(stages)
    rows = []
    first = True
    for name, fit in fits.items():
        rep = {r["stage"]: r for r in stiffness_report(fit.model, fit.demos)}
        for s in stages or list(rep):
            if first:
                rows.append(_ablation_row("teacher (truth)", s, rep[s], truth=True))
            rows.append(_ablation_row(name, s, rep[s], truth=False,
                                      seconds=fit.model.learn_times.total))
        first = False
    return pd.DataFrame(rows).set_index(["variant", "stage"])


def _ablation_row(name, stage, r, *, truth, seconds=np.nan):
    tag = "true" if truth else "learned"
    row = {"variant": name, "stage": stage}
    cols = ("K_t eig min", "K_t eig max", "K_t,zz", "K_r eig min", "K_r eig max", "K_r,zz")
    if f"K_trans_{tag}" not in r:  # a stage that no component represents
        row.update({c: np.nan for c in cols})
    else:
        for key, short in (("trans", "K_t"), ("rot", "K_r")):
            ev = r[f"eig_{key}_{tag}"]
            row[f"{short} eig min"] = ev[0]
            row[f"{short} eig max"] = ev[-1]
            row[f"{short},zz"] = np.array(r[f"K_{key}_{tag}"])[2, 2]
    row["fit [s]"] = seconds
    return row


def plot_variants(fits: Mapping[str, SkillFit], stages: Sequence[str] | None = None,
                  pre: float = 0.3):
    """``K_zz`` (translational, left; rotational, right) along demonstration 0 through the most
    responsible component, for each variant of ``fits`` (:func:`fit_variants`), and the
    teacher's stage truth (black); time relative to the start of the first of ``stages``."""
    fits = dict(fits)
    first = next(iter(fits.values()))
    stages = FIG5_STAGES.get(first.skill) if stages is None else tuple(stages)
    names = _stage_names(first.demos)
    d0 = first.demos[0]
    t = d0.t - _stage_start(d0, names.index(stages[0]))
    sel = t >= -pre
    fig, axes = plt.subplots(1, 2, figsize=(9.8, 4.6), layout="constrained")
    Kt = _teacher_along_time(d0)
    styles = ["-", "--", "-.", ":", (0, (5, 1)), (0, (3, 1, 1, 1)), (0, (1, 1))]
    for j, (kind, sl, unit) in enumerate(BLOCKS):
        ax = axes[j]
        for i, (name, fit) in enumerate(fits.items()):
            K, _ = _stiffness_along_time(fit, 0)
            ax.step(t[sel], K[sel, sl, sl][:, 2, 2], where="post", lw=1.4,
                    ls=styles[i % len(styles)], color=f"C{i}", label=name)
        ax.step(t[sel], Kt[sel, sl, sl][:, 2, 2], where="post", color="k", lw=2.0,
                label="teacher (truth)")
        ax.set_yscale("log")
        ax.set_xlabel(f"t - start of '{stages[0]}' [s]")
        ax.set_ylabel(f"{kind} $K_{{zz}}$ [{unit}]")
        ax.set_title(f"{first.skill}: {kind} $K_{{zz}}$, demo 0", fontsize=10)
    h, lab = axes[0].get_legend_handles_labels()
    fig.legend(h, lab, loc="outside lower center", ncol=3, fontsize=8)
    return fig


# ---------------------------------------------------------------------------------------------
# Fig. 5
# ---------------------------------------------------------------------------------------------
def model_attractors(fit: SkillFit) -> list[np.ndarray]:
    """The attractor demonstrations the TP-HSMM of ``fit`` was fitted to, one (T, 7) array per
    demonstration: eq. 5 with the initial gains ``K_p`` for a single pass; after
    ``attractor_iterations = n > 0``, ``Exp_x(S_t u_t)`` with the compliance of the previous
    pass, ``S_t = sum_k p_{t,k} K_k^-1``, mixed with the final responsibilities (the previous
    pass's are not kept; they differ little once the iteration settles). The pose itself for
    the pose baseline."""
    sk = fit.model
    hist = getattr(sk, "stiffness_history", np.zeros((0,)))
    out = []
    for m, d in enumerate(fit.demos):
        if not sk.use_force:
            out.append(d.pose.copy())
            continue
        u = control_input(d.twist, d.accel, d.wrench, sk.K_d)
        if sk.attractor_iterations > 0 and len(hist) >= 2:
            S_k = np.linalg.inv(hist[-2])
            S_t = np.einsum("tk,kij->tij", sk.model.responsibilities[m], S_k)
            out.append(R3S3.exp(d.pose, np.einsum("tij,tj->ti", S_t, u)))
        else:
            out.append(sk.observation(d.pose, d.twist, d.accel, d.wrench, sk.K_p))
    return out


def _yaw(q: np.ndarray, q_ref: np.ndarray) -> np.ndarray:
    """Rotation about world z of ``q`` relative to ``q_ref`` [rad] (z of the world-frame
    rotation vector of ``q q_ref^-1``)."""
    return quat_log(quat_mul(q, quat_conj(q_ref)))[..., 2]


def _window(fit: SkillFit, stages: Sequence[str]):
    names = _stage_names(fit.demos)
    idx = [names.index(s) for s in stages]
    starts = [_stage_start(d, idx[0]) for d in fit.demos]
    owner = component_stages(fit)
    comps = np.flatnonzero(np.isin(owner, idx))
    return names, idx, starts, comps


def _stiffness_along_time(fit: SkillFit, m: int):
    """K of the most responsible component at each step of demonstration m: (T, 6, 6), (T,)."""
    r = fit.model.model.responsibilities[m]
    k = r.argmax(axis=1)
    return fit.model.K[k], k


def _teacher_along_time(demo: Demo) -> np.ndarray:
    """The teacher's stage stiffness (world frame, 6x6 block diagonal) at each step, from the
    stage labels and ``meta["teacher"]["stages"]`` (for comparison only)."""
    stages = {s["index"]: s for s in demo.meta["teacher"]["stages"]}
    out = np.zeros((demo.T, 6, 6))
    for i in np.unique(demo.stage):
        s = stages[int(i)]
        out[demo.stage == i, :3, :3] = s["K_trans"]
        out[demo.stage == i, 3:, 3:] = s["K_rot"]
    return out


def _draw_column(axes, fit: SkillFit, stages: Sequence[str], pre: float, colors):
    sk = fit.model
    names, idx, starts, comps = _window(fit, stages)
    ax_z, ax_yaw, ax_kt, ax_kr = axes
    ends = [d.t[-1] - s for d, s in zip(fit.demos, starts, strict=True)]
    t_end = max(ends)
    times = component_times(fit, ref_stage=stages[0])
    # stage shading of demo 0 (relative time)
    d0 = fit.demos[0]
    for ax in axes:
        for i in range(len(names)):
            rows = np.flatnonzero(d0.stage == i)
            if rows.size == 0:
                continue
            a, b = d0.t[rows[0]] - starts[0], d0.t[min(rows[-1] + 1, d0.T - 1)] - starts[0]
            if b < -pre or a > t_end:
                continue
            ax.axvspan(max(a, -pre), b, color=STAGE_COLORS[i % len(STAGE_COLORS)], lw=0, zorder=0)
            if ax is ax_z:
                ax.text(0.5 * (max(a, -pre) + min(b, t_end)), 1.0, names[i],
                        transform=ax.get_xaxis_transform(), ha="center", va="bottom",
                        fontsize=8, color="0.3")
        ax.set_xlim(-pre, t_end)
    # top: demonstrated pose, attractor (eq. 5, initial gains) and the Gaussians
    ys = model_attractors(fit)
    for m, (d, t0) in enumerate(zip(fit.demos, starts, strict=True)):
        c = colors[m % len(colors)]
        t = d.t - t0
        sel = t >= -pre
        y = ys[m]
        q_ref = d.pose[np.flatnonzero(sel)[0], 3:]
        z_ref = d.pose[np.flatnonzero(sel)[0], 2]
        ax_z.plot(t[sel], 1e3 * (d.pose[sel, 2] - z_ref), color=c, lw=1.0, ls="--",
                  label=f"demo {m}: pose $x$")
        ax_z.plot(t[sel], 1e3 * (y[sel, 2] - z_ref), color=c, lw=1.6,
                  label=f"demo {m}: attractor $y$")
        ax_yaw.plot(t[sel], np.degrees(_yaw(d.pose[sel, 3:], q_ref)), color=c, lw=1.0, ls="--")
        ax_yaw.plot(t[sel], np.degrees(_yaw(y[sel, 3:], q_ref)), color=c, lw=1.6)
        means, covs = sk.global_gaussians(sk.frames_from_poses(sk.demo_frames[m]))
        for k in comps:
            tm, ts = times[m, k]
            for ax, val, sd in (
                (ax_z, 1e3 * (means[k, 2] - z_ref), 1e3 * np.sqrt(covs[k, 2, 2])),
                (ax_yaw, np.degrees(_yaw(means[k, 3:], q_ref)), np.degrees(np.sqrt(covs[k, 5, 5]))),
            ):
                ax.add_patch(Ellipse((tm, val), 2 * 2 * max(ts, DT), 2 * 2 * sd, facecolor=c,
                                     alpha=0.18, edgecolor=c, lw=0.6))
                if m == 0 and ax is ax_z:
                    ax.text(tm, val, str(k), fontsize=6, ha="center", va="center", color="0.15")
    ax_z.set_ylabel("z - z(window start) [mm]")
    ax_yaw.set_ylabel("rotation about z [deg]")
    # stiffness along time: the most responsible component (demo 0), teacher's stage truth
    K, kseq = _stiffness_along_time(fit, 0)
    Kt = _teacher_along_time(d0)
    t = d0.t - starts[0]
    sel = t >= -pre
    st = sk.stiffness
    for ax, (kind, sl, unit), b in ((ax_kt, BLOCKS[0], 0), (ax_kr, BLOCKS[1], 1)):
        ev = np.linalg.eigvalsh(K[:, sl, sl])
        evt = np.linalg.eigvalsh(Kt[:, sl, sl])
        ax.fill_between(t[sel], ev[sel, 0], ev[sel, -1], step="post", color="tab:blue",
                        alpha=0.2, lw=0, label="learned: eigenvalue range")
        ax.step(t[sel], K[sel, sl, sl][:, 2, 2], where="post", color="tab:blue", lw=1.8,
                label="learned: $K_{zz}$")
        ax.step(t[sel], evt[sel, 0], where="post", color="k", lw=0.8, ls=":")
        ax.step(t[sel], evt[sel, -1], where="post", color="k", lw=0.8, ls=":",
                label="teacher: eigenvalue range")
        ax.step(t[sel], Kt[sel, sl, sl][:, 2, 2], where="post", color="k", lw=1.6,
                label="teacher: $K_{zz}$")
        ax.axhline(st.K_max[0, b], color="tab:red", lw=0.8, ls="--", label="bounds")
        ax.axhline(st.K_min[0, b], color="tab:red", lw=0.8, ls="--")
        ax.axhline(sk.K_p[sl, sl][2, 2], color="tab:green", lw=0.9, ls="-.",
                   label="initial gain $K_p$ (eq. 5)")
        # component changes (demo 0)
        changes = np.flatnonzero(np.diff(kseq) != 0) + 1
        for j in changes:
            if t[j] >= -pre:
                ax.axvline(t[j], color="0.6", lw=0.4)
        ax.set_yscale("log")
        ax.set_ylabel(f"{kind} K [{unit}]")
    ax_kr.set_xlabel(f"t - start of '{stages[0]}' [s]")
    evt_t = np.linalg.eigvalsh(Kt[sel, :3, :3])
    evt_r = np.linalg.eigvalsh(Kt[sel, 3:, 3:])
    lo_t, hi_t = sk.stiffness.K_min[0, 0], sk.stiffness.K_max[0, 0]
    ax_kt.set_ylim(0.6 * min(lo_t, evt_t.min()), 1.8 * max(hi_t, sk.K_p[2, 2]))
    lo_r, hi_r = sk.stiffness.K_min[0, 1], sk.stiffness.K_max[0, 1]
    ax_kr.set_ylim(0.6 * min(lo_r, evt_r.min()), 1.8 * max(hi_r, sk.K_p[5, 5]))


def fig5(fits: Mapping[str, SkillFit] | None = None, *, root: str | os.PathLike | None = None,
         stages: Mapping[str, Sequence[str]] | None = None, pre: float = 0.3,
         title: str | None = None, **options):
    """Paper Fig. 5 re-done: one column per skill of ``stages`` (default :data:`FIG5_STAGES`:
    insert_shaft push, slide_peg twist + push), four rows:

    1. the attractor model along z: demonstrated z (dashed) and the attractor z the model was
       fitted to (solid, :func:`model_attractors`: eq. 5 with the initial gains for a single
       pass) of every demonstration, relative to the window start, and each
       component's Gaussian in that demonstration's frames (2-sigma ellipses: time from the
       responsibilities, z from the global Gaussian; numbers = component index);
    2. the same for the rotation about world z (the twist);
    3. the optimised translational stiffness along demonstration 0, through the most responsible
       component (``K_zz`` and the eigenvalue range), beside the teacher's true hand stiffness
       of each stage (from the stage labels and meta, for comparison only), the bounds and the
       initial gain ``K_p``; grey lines: component changes;
    4. the same for the rotational stiffness.

    ``fits``: skill -> :class:`SkillFit` (fitted with :func:`fit_skill` if not given, with
    ``options``); ``title``: a line above the figure (e.g. :func:`describe` of the fits).
    Returns the matplotlib Figure.
    """
    stages = dict(FIG5_STAGES if stages is None else stages)
    fits = dict(fits or {})
    for s in stages:
        if s not in fits:
            fits[s] = fit_skill(s, root=root, **options)
    fig, axes = plt.subplots(4, len(stages), figsize=(4.9 * len(stages), 11.5), sharex="col",
                             layout="constrained", squeeze=False)
    for j, (skill, st) in enumerate(stages.items()):
        _draw_column(axes[:, j], fits[skill], st, pre, DEMO_COLORS)
        axes[0, j].set_title(f"{skill}: {' + '.join(st)}", fontsize=11, pad=14)
    axes[0, 0].legend(fontsize=7, loc="lower left")
    h, lab = axes[2, 0].get_legend_handles_labels()
    fig.legend(h, lab, loc="outside lower center", ncol=3, fontsize=8)
    if title:
        fig.suptitle(title, fontsize=9)
    return fig


def plot_excitation(analysis, skill: str = "", stages: Sequence[str] | None = None,
                    tremor_hz: float | None = None, K_d: float = 40.0):
    """The decomposition of :func:`excitation_analysis` per component: for each block, the
    stiffness along the mean-input direction (learned, the 1-D prediction, the mean's and the
    fluctuations' verdicts, the teacher's) and the learned one orthogonal to it, on a log
    scale, and ``rho`` (bottom). ``stages``: restrict to components of these stages;
    ``tremor_hz``: draw :func:`oscillation_stiffness` of that frequency (dotted)."""
    df = analysis.reset_index()
    if stages is not None:
        df = df[df["stage"].isin(stages)]
    fig, axes = plt.subplots(2, 2, figsize=(9.8, 6.4), sharex=True, layout="constrained",
                             height_ratios=(2.2, 1))
    order = list(dict.fromkeys(analysis.reset_index()["stage"]))
    for j, (kind, _, unit) in enumerate(BLOCKS):
        d = df[df["block"] == kind].sort_values("k")
        x = d["k"].to_numpy()
        ax = axes[0, j]
        for s, g in d.groupby("stage", sort=False):
            ax.axvspan(g["k"].min() - 0.5, g["k"].max() + 0.5, lw=0, zorder=0,
                       color=STAGE_COLORS[order.index(s) % len(STAGE_COLORS)])
            ax.text(0.5 * (g["k"].min() + g["k"].max()), 1.0, s, ha="center", va="bottom",
                    fontsize=8, color="0.3", transform=ax.get_xaxis_transform())
        hi = float(d["K_max"].max())
        lo = float(d["K_min"].min())
        ax.plot(x, d["k_learned (mean)"], "o", color="tab:blue", ms=6,
                label="learned, along $\\bar u$")
        ax.plot(x, d["k_1d (mean)"], "o", mfc="none", mec="k", ms=9,
                label="1-D prediction, along $\\bar u$")
        ax.plot(x, d["k_mean (mean)"], "_", color="tab:green", ms=12, mew=2,
                label="what the mean says ($1/c_{mean}$)")
        fluct = np.minimum(d["k_fluct (mean)"].to_numpy(float), 3 * hi)  # inf -> the top
        ax.plot(x, fluct, "x", color="tab:purple", ms=6,
                label="what the fluctuations say ($1/c_{fluct}$; top: $\\leq 0$ or beyond)")
        ax.plot(x, d["k_learned (perp)"], "s", color="tab:orange", ms=4,
                label="learned, orthogonal to $\\bar u$")
        ax.plot(x, d["k_teacher (mean)"], "*", color="k", ms=7, label="teacher, along $\\bar u$")
        ax.axhline(hi, color="tab:red", lw=0.8, ls="--", label="bounds")
        ax.axhline(lo, color="tab:red", lw=0.8, ls="--")
        lo_plot = min(0.5 * lo, 0.7 * float(d["k_teacher (mean)"].min()))
        if tremor_hz is not None:
            ax.axhline(float(oscillation_stiffness(tremor_hz, K_d)), color="tab:purple", lw=0.8,
                       ls=":", label=f"tremor: $K_d^2 + (2\\pi f)^2$, f = {tremor_hz:.1f} Hz")
        ax.set_yscale("log")
        ax.set_ylim(lo_plot, 4 * hi)
        ax.set_ylabel(f"{kind} K [{unit}]")
        ax.set_title(f"{skill} {kind}".strip(), fontsize=10, pad=14)
        axb = axes[1, j]
        axb.semilogy(x, d["rho (mean)"], "o-", color="tab:blue", ms=4, lw=0.8)
        axb.set_ylabel("$\\rho$ along $\\bar u$")
        axb.set_xlabel("component k")
        axb.set_ylim(min(1e-4, 0.5 * float(d["rho (mean)"].min())), 1.5)
    h, lab = axes[0, 0].get_legend_handles_labels()
    fig.legend(h, lab, loc="outside lower center", ncol=3, fontsize=8)
    return fig


def plot_table1(df):
    """Left: learning time per skill, ours (median, this machine) against the paper's (8-core
    Xeon), attractor model and stiffness model side by side, log scale. Right: the attractor
    model's share ``t(Theta_y) / (t(Theta_y) + t(K*))`` (the paper: "split the time equally").
    ``df`` is the DataFrame of :func:`table1`."""
    fig, (ax, axr) = plt.subplots(1, 2, figsize=(9.5, 4.0), layout="constrained",
                                  width_ratios=(1.8, 1))
    x = np.arange(len(df))
    w = 0.2
    bars = (("paper t(Θ_y) [s]", "paper: $\\Theta_y$", "#9ecae1", -1.5),
            ("paper t(K*) [s]", "paper: $K^\\star$", "#3182bd", -0.5),
            ("t_attractor_s", "ours: $\\Theta_y$", "#fdae6b", 0.5),
            ("t_stiffness_s", "ours: $K^\\star$", "#e6550d", 1.5))
    for col, label, color, off in bars:
        ax.bar(x + off * w, df[col], w, color=color, label=label)
    ax.set_yscale("log")
    ax.set_xticks(x, df["skill"], rotation=20, fontsize=9)
    ax.set_ylabel("learning time [s]")
    ax.set_title("learning time per model (log scale)", fontsize=10)
    ax.legend(fontsize=9, ncol=2)
    ax.grid(axis="y", which="major", lw=0.4, color="0.8")
    ours = df["t_attractor_s"] / (df["t_attractor_s"] + df["t_stiffness_s"])
    paper = df["paper t(Θ_y) [s]"] / (df["paper t(Θ_y) [s]"] + df["paper t(K*) [s]"])
    axr.bar(x - 0.2, paper, 0.4, color="#3182bd", label="paper")
    axr.bar(x + 0.2, ours, 0.4, color="#e6550d", label="ours")
    axr.axhline(0.5, color="0.3", lw=0.8, ls="--")
    axr.set_ylim(0, 1)
    axr.set_xticks(x, df["skill"], rotation=35, fontsize=8)
    axr.set_ylabel("$t(\\Theta_y) / (t(\\Theta_y) + t(K^\\star))$")
    axr.set_title("attractor model's share", fontsize=10)
    axr.legend(fontsize=9)
    return fig


# ---------------------------------------------------------------------------------------------
# The Fig. 5 page's values
# ---------------------------------------------------------------------------------------------
#: A component of insert_shaft's *steady* push: the share of fluctuation in its input along
#: the push, rho, is below 1 % (the force is large and nearly constant; the contact onset has a
#: large rho).
STEADY_RHO = 0.01


def fig5_tables(fits: Mapping[str, Mapping[str, SkillFit]]) -> dict:
    """:func:`stage_table` of every fit of every procedure: ``{(procedure, skill): table}``."""
    return {(proc, s): stage_table(f) for proc, by_skill in fits.items()
            for s, f in by_skill.items()}


def push_components(analysis):
    """The translational rows of :func:`excitation_analysis` of insert_shaft in its push, and
    those of the steady push (rho below :data:`STEADY_RHO`)."""
    a = analysis.xs("translational", level="block")
    push = a[a["stage"] == "push"]
    return push, push[push["rho (mean)"] < STEADY_RHO]


def fig5_paper_values(tabs: Mapping, ana: Mapping, motion: Mapping) -> dict:
    """The Fig. 5 page's values of the paper's procedure: the stage stiffness of insert_shaft's
    push, approach and wiggle and of slide_peg's twist (``tabs``, :func:`fig5_tables`), the
    contact onset and the steady push (``ana``, :func:`excitation_analysis` per skill), the
    rotational eigenvalues, and what the demonstrations do in the push and the twist
    (``motion``, :func:`stage_motion` per (skill, stage))."""
    ins, peg = tabs[("paper", "insert_shaft")], tabs[("paper", "slide_peg")]
    push, steady = push_components(ana["insert_shaft"])
    onset = push["k_learned (mean)"].idxmax()
    rot_all = pd.concat([a.xs("rotational", level="block") for a in ana.values()])
    mp = motion[("insert_shaft", "push")]
    tw = motion[("slide_peg", "twist")]["rotation about z [deg]"].abs()
    push_zz = ins.loc["push", "K_t,zz learned"]
    return {
        "ins_push_zz": push_zz, "ins_push_zz_true": ins.loc["push", "K_t,zz teacher"],
        "ins_app_zz": ins.loc["approach", "K_t,zz learned"],
        "ins_wig_zz": ins.loc["wiggle", "K_t,zz learned"],
        "push_vs": Md("less" if push_zz < min(ins.loc["approach", "K_t,zz learned"],
                                              ins.loc["wiggle", "K_t,zz learned"])
                      else "not more"),
        "onset_k": int(onset), "onset_K": push.loc[onset, "k_learned (mean)"],
        "onset_rho": push.loc[onset, "rho (mean)"], "steady_n": len(steady),
        "steady_first": int(steady.index[0]), "steady_min": steady["k_learned (mean)"].min(),
        "steady_max": steady["k_learned (mean)"].max(), "steady_f": steady["|ubar|"].median(),
        "steady_perp": steady["k_learned (perp)"].min(),
        "max_eig_min": min(float(a.xs("translational", level="block")["K max eig"].min())
                           for a in ana.values()),
        "twist_rz": peg.loc["twist", "K_r,zz learned"],
        "twist_rz_true": peg.loc["twist", "K_r,zz teacher"],
        "rot_min": rot_all["K min eig"].min(), "rot_med": rot_all["K min eig"].median(),
        "ins_push_rot": ins.loc["push", "K_r,zz learned"],
        "push_dz": -mp["dz [mm]"].mean(), "push_fz": mp["median f_z [N]"].mean(),
        "push_off": -mp["median y_z - x_z [mm]"].mean(),
        "twist_max": tw.max(), "twist_min": tw.min(),
    }


def fig5_consistent_values(tabs: Mapping, shaft: SkillFit) -> dict:
    """The Fig. 5 page's values of the self-consistent mean without a prior (``tabs`` of
    :func:`fig5_tables` with procedure ``"lfd"``; ``shaft``: that fit of insert_shaft): stage
    stiffness of both skills, whether the push is the stiffest stage and the twist the softest
    rotation, the push's attractor offset and the default bounds."""
    li, lp = tabs[("lfd", "insert_shaft")], tabs[("lfd", "slide_peg")]
    others = [lp.loc[s, "K_r,zz learned"] for s in lp.index if s != "twist"]
    b = shaft.model.bounds
    lm = stage_motion(shaft, "push")
    return {
        "l_push_zz": li.loc["push", "K_t,zz learned"],
        "l_push_min": float(li.loc["push", "K_t eig learned [N/m]"].split(" / ")[0]),
        "l_app_zz": li.loc["approach", "K_t,zz learned"],
        "l_app_true": li.loc["approach", "K_t,zz teacher"],
        "l_wig_zz": li.loc["wiggle", "K_t,zz learned"],
        "l_push_rot": li.loc["push", "K_r,zz learned"],
        "l_twist_rz": lp.loc["twist", "K_r,zz learned"],
        "l_twist_tz": lp.loc["twist", "K_t,zz learned"],
        "l_peg_push_zz": lp.loc["push", "K_t,zz learned"],
        "l_peg_push_true": lp.loc["push", "K_t,zz teacher"],
        "l_rot_others_min": min(others),
        "l_twist_vs": Md("the lowest of all its stages" if lp.loc["twist", "K_r,zz learned"]
                         < min(others) else "not lower than in its other stages"),
        "l_push_vs": Md("higher than" if li.loc["push", "K_t,zz learned"]
                        > max(li.loc["approach", "K_t,zz learned"],
                              li.loc["wiggle", "K_t,zz learned"]) else "not higher than"),
        "l_push_off": -lm["median y_z - x_z [mm]"].mean(),
        "l_kmax": float(np.max(b.trans_max)), "l_kmin": float(np.min(b.trans_min)),
        "l_rmin": float(np.min(b.rot_min)),
        "l_twist_ratio": lp.loc["twist", "K_r,zz learned"] / lp.loc["twist", "K_r,zz teacher"],
        "l_bound_note": Md("would not let it reach the teacher's value anyway"
                           if np.min(b.rot_min) > lp.loc["twist", "K_r,zz teacher"]
                           else "would let it go lower"),
    }


def fig5_excitation_values(ana: Mapping, freq: Mapping, fits: Mapping[str, SkillFit]) -> dict:
    """The Fig. 5 page's values of the excitation analysis (``ana`` per skill, the paper's
    procedure; ``freq``: :func:`fluctuation_frequency` per skill; ``fits``: the paper's fits,
    for the teacher's tremor): what the mean says, how well the 1-D formula predicts the SDP,
    the share of components at a bound, the tremor line and its stiffness, and the steady push's
    rho, its iterations to move (:func:`iterations_to_move`) and how often its fluctuations
    say "stiffer than the bound"."""
    both = pd.concat(ana, names=["skill"])
    tr = both.xs("translational", level="block")
    ro = both.xs("rotational", level="block")
    ratio = np.exp(np.abs(np.log(tr["k_learned (mean)"] / tr["k_1d (mean)"])))
    f_all = np.concatenate(list(freq.values()))
    f_true = np.array([d.meta["teacher"]["tremor"]["f0_hz"] for f in fits.values()
                       for d in f.demos])
    kf = ro["k_fluct (perp)"][np.isfinite(ro["k_fluct (perp)"])]
    _, steady = push_components(ana["insert_shaft"])
    its = iterations_to_move(steady["rho (mean)"])
    return {
        "kmean_med": both["k_mean (mean)"].median(),
        "kmean_q25": both["k_mean (mean)"].quantile(0.25),
        "kmean_q75": both["k_mean (mean)"].quantile(0.75),
        "pred_med": 100 * (ratio.median() - 1), "pred_q90": 100 * (ratio.quantile(0.9) - 1),
        "perp_bound": 100 * tr["at bound (perp)"].mean(),
        "rot_bound": 100 * ro["at bound (mean)"].mean(),
        "f_min": f_all.min(), "f_max": f_all.max(),
        "f_true_min": f_true.min(), "f_true_max": f_true.max(),
        "k_trem_min": float(oscillation_stiffness(f_all.min())),
        "k_trem_max": float(oscillation_stiffness(f_all.max())),
        "kf_rot_med": kf.median(),
        "steady_rho_max": steady["rho (mean)"].max(),
        "steady_rho_min": steady["rho (mean)"].min(),
        "its_min": its.min(), "its_max": its.max(),
        "steady_kf_inf": 100 * np.mean(~np.isfinite(steady["k_fluct (mean)"])
                                       | (steady["k_fluct (mean)"] > ANALYSIS_BOUNDS.trans_max)),
    }


def fig5_ablation_values(abl: Mapping, variants: Mapping) -> dict:
    """The Fig. 5 page's values of the ablations (``abl``: :func:`stiffness_ablation` per
    skill; ``variants``: the fits of :func:`fit_variants` per skill): the push's K_zz for each
    initial gain, iteration count and objective, the twist's rotational K_zz, the
    self-consistent mean (NaN if the skill does not support it) and the push components after
    five attractor iterations."""
    shaft, peg = abl["insert_shaft"], abl["slide_peg"]

    def zz(name, stage="push", col="K_t,zz", table=shaft):
        return table.loc[(name, stage), col]

    paper_obj = "paper objective ||sum eps|| (eq. 7 literally)"
    have_sc = "self-consistent mean, 1 pass" in shaft.index.get_level_values(0)
    a5 = excitation_analysis(variants["insert_shaft"]["model mean, 5 attractor iterations"])
    a5 = a5.xs("translational", level="block")
    a5_push = a5[a5["stage"] == "push"]
    return {
        "kp150": zz("model mean, K_p = 150 N/m"), "kp400": zz("paper: model mean, 1 pass"),
        "kp1000": zz("model mean, K_p = 1000 N/m"),
        "it1": zz("model mean, 1 attractor iteration"),
        "it5": zz("model mean, 5 attractor iterations"),
        "paper_zz": zz(paper_obj), "paper_min": zz(paper_obj, col="K_t eig min"),
        "kr20_twist": zz("model mean, K_p,rot = 20 Nm/rad", "twist", "K_r,zz", peg),
        "paper_twist_rz": zz(paper_obj, "twist", "K_r,zz", peg),
        "sc400": zz("self-consistent mean, 1 pass") if have_sc else np.nan,
        "sc1000": zz("self-consistent mean, K_p = 1000 N/m") if have_sc else np.nan,
        "sc_twist_rz": (zz("self-consistent mean, 1 pass", "twist", "K_r,zz", peg) if have_sc
                        else np.nan),
        "it5_steady_max": a5_push[a5_push["rho (mean)"] < STEADY_RHO]["k_learned (mean)"].max(),
        "it5_onset_max": a5_push["k_learned (mean)"].max(),
    }


def prior_sweep(consistent: Mapping[str, SkillFit], prior: Mapping[str, SkillFit],
                variances: Sequence[float] = (1.0, 10.0)):
    """:func:`fig5_pattern` for the prior's strength: variance 0 (no prior, the fits
    ``consistent``), the default 3 (``prior``) and ``variances`` (fitted here from the same
    demonstrations). A DataFrame indexed by variant, sorted by the variance."""
    sweep = {s: fit_variants(s, prior_variants(tuple(variances)), demos=f.demos)
             for s, f in consistent.items()}
    sweep = {s: {"prior var = 0": consistent[s], **sweep[s], "prior var = 3": prior[s]}
             for s in sweep}
    rows = []
    for name in sweep["insert_shaft"]:
        pk = fig5_pattern(sweep["insert_shaft"][name], sweep["slide_peg"][name])
        rows.append({"variant": name,
                     **{k: round(v, 2 if "ratio" in k else 0) for k, v in pk.items()}})
    rows.sort(key=lambda r: float(r["variant"].split("= ")[1]))
    return pd.DataFrame(rows).set_index("variant")


def fig5_prior_values(pattern: Mapping, pattern0: Mapping) -> dict:
    """The Fig. 5 page's values of the MAP prior: its settings (:data:`FIG5_PRIOR`) and
    :func:`fig5_pattern` with (``pr_``) and without (``pr0_``) it."""
    v = {"pr_var": FIG5_PRIOR.var_trans, "pr_k0": FIG5_PRIOR.K_trans, "pr_r0": FIG5_PRIOR.K_rot}
    for key in ("push_trans", "shaft_other_trans", "push_ratio", "twist_rot", "peg_other_rot",
                "twist_ratio"):
        v[f"pr_{key}"] = pattern[key]
        v[f"pr0_{key}"] = pattern0[key]
    push, twist = pattern["push_ratio"] > 1.0, pattern["twist_ratio"] > 1.0
    v["pr_pattern"] = Md(
        "the paper's Fig. 5 pattern, in both halves" if push and twist else
        "the paper's pattern in translation only: the twist is *not* the stiffest stage in "
        "rotation here (the teacher's grip is loose about the peg's axis, so that the "
        "chamfers of the teeth can turn it)" if push else
        "the paper's pattern in rotation only" if twist else
        "not the paper's Fig. 5 pattern in either half")
    return v


def plot_prior_excitation(prior: Mapping[str, SkillFit]):
    """Each component's largest learned eigenvalue against the largest variance of its centred
    input u (``StiffnessResult.excitation``), per block, coloured by the teacher's stage that
    owns the component; the dashed line is the prior's variance."""
    fig, axes = plt.subplots(1, 2, figsize=(10, 3.6))
    for skill, mk in (("insert_shaft", "o"), ("slide_peg", "s")):
        st = prior[skill].model.stiffness
        owner = component_stages(prior[skill])
        names = _stage_names(prior[skill].demos)
        for b, (ax, unit) in enumerate(zip(axes, ("N/m", "Nm/rad"), strict=True)):
            kmax = np.linalg.eigvalsh(st.K[:, 3 * b:3 * b + 3, 3 * b:3 * b + 3])[:, -1]
            for s_i, s_name in enumerate(names):
                sel = owner == s_i
                if sel.any():
                    ax.scatter(st.excitation[sel, b, -1], kmax[sel], marker=mk, s=22,
                               label=f"{skill}: {s_name}")
            ax.axvline(FIG5_PRIOR.var_trans, color="k", lw=0.8, ls="--")
            ax.set(xscale="log", xlabel="largest variance of u in the component [N² / Nm²]",
                   ylabel=f"largest learned eigenvalue [{unit}]",
                   title=("translational", "rotational")[b])
    axes[1].legend(fontsize=6, ncol=2)
    fig.tight_layout()
    return fig
