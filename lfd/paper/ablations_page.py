"""The book's page *Ablations*: which parts of the method matter.

The sweep (:mod:`lfd.eval.ablations`, stored in ``data/results/ablations*``) runs variants of
``ours`` that change one choice each, on the same seeded scenes; the page reads it. Here are the
page's figures (success per variant, outcome by reason, the N and M curves, the learning times)
and the values its text glues in: a computed sentence per variant against ``ours``
(:func:`verdict`, significant at :data:`SIGNIFICANCE`), where press_pcb's presses land, which
curves drop (:data:`CURVE_DROP`), the learning times and the choice of the default objective.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import matplotlib.pyplot as plt
import numpy as np

from lfd.paper.glue import Md
from lfd.paper.tables import ablations
from lfd.sim.tasks import params as P

__all__ = ["FIXED_GROUPS", "VARIANTS", "SIGNIFICANCE", "CURVE_DROP", "skill_colors",
           "sweep_values", "fixed_variants", "plot_variant_rates", "variant_counts", "verdict",
           "comparison_values", "reason_counts", "plot_reasons", "press_table", "press_values",
           "plot_curves", "curve_values", "learning_times", "plot_learning_times",
           "learning_values", "objective_values", "stiffness_maxima"]

#: The groups of one-change variants (``ours`` is the "reference"; N and M are the curves).
FIXED_GROUPS = ("stiffness", "objective", "learning", "manifold")
#: The one-change variants the text has a sentence for.
VARIANTS = ("ours-fixedK", "ours-noprior", "ours-paperobj", "ours-singlepass", "ours-euclid",
            "ours-eq5rot", "ours-nocap")
#: Level of Fisher's exact test at which a variant is called "significantly" better or worse.
SIGNIFICANCE = 0.05
#: A curve "drops" where the success rate falls by at least this much from one value of N or M
#: to the next: with the sweep's few trials per point, smaller steps are within the noise.
CURVE_DROP = 0.2


def skill_colors(meta: Mapping) -> dict:
    """A colour per skill of the sweep's cells, in their order."""
    return {s: f"C{i}" for i, s in enumerate(dict.fromkeys(s for s, _ in meta["cells"]))}


def sweep_values(meta: Mapping, trials) -> dict:
    """The sweep's size the text quotes: trials per cell, cells, runs, minutes, errors."""
    return {"n_trials": int(meta["trials"]), "n_cells": len(meta["cells"]),
            "n_runs": len(trials), "sweep_min": meta["wall_s"] / 60,
            "sweep_errors": meta["errors"]}


def fixed_variants(summary, meta: Mapping):
    """The summary rows of ``ours`` and the one-change variants, and the methods in the
    sweep's order."""
    variants = summary[summary["group"].isin(["reference", *FIXED_GROUPS])]
    order = [m for m in meta["methods"] if m in set(variants["method"])]
    return variants, order


def plot_variant_rates(variants, order: Sequence[str], colors: Mapping, n_trials: int):
    """Success rate of each variant per skill with its Wilson 95 % interval."""
    skills = list(dict.fromkeys(variants["skill"]))
    fig, ax = plt.subplots(figsize=(8.5, 3.6))
    width = 0.8 / len(skills)
    for j, skill in enumerate(skills):
        g = variants[variants["skill"] == skill].set_index("method").reindex(order)
        x = np.arange(len(order)) + (j - (len(skills) - 1) / 2) * width
        ok = g["rate"].notna().to_numpy()
        ax.errorbar(x[ok], g["rate"][ok], yerr=[(g["rate"] - g["ci_low"])[ok],
                    (g["ci_high"] - g["rate"])[ok]], fmt="o", capsize=3, label=skill,
                    color=colors[skill])
    ax.set_xticks(range(len(order)), order)
    ax.set_ylim(-0.05, 1.05)
    ax.set_ylabel("success rate")
    ax.set_title(f"Variants of the method ({n_trials} trials per cell, Wilson 95 % intervals)")
    ax.grid(axis="y", alpha=0.3)
    ax.legend(loc="lower left", fontsize=8)
    fig.tight_layout()
    return fig


def variant_counts(variants, order: Sequence[str]):
    """Successes/trials per variant (rows) and skill (columns)."""
    return variants.assign(successes=lambda d: d["successes"].astype(str) + "/"
                           + d["trials"].astype(str)).pivot(
        index="method", columns="skill", values="successes").reindex(order)


def verdict(compare, method: str, alpha: float = SIGNIFICANCE) -> Md:
    """A sentence for a variant from :func:`lfd.eval.ablations.compare_to_reference`: per
    skill, its counts against ``ours``, better / worse / the same (significantly if Fisher's
    p < ``alpha``) and the p-value; "not run" if the variant is not in the sweep."""
    rows = compare[compare["method"] == method]
    parts = []
    for _, r in rows.iterrows():
        sig = "significantly " if r["fisher_p"] < alpha else ""
        if r["delta_rate"] < 0:
            word = f"{sig}worse"
        elif r["delta_rate"] > 0:
            word = f"{sig}better"
        else:
            word = "the same"
        parts.append(f"{r['skill']} {r['variant']} against {r['ours']} ({word}, "
                     f"p = {r['fisher_p']:.2g})")
    return Md("; ".join(parts) if parts else "not run")


def comparison_values(compare, summary) -> dict:
    """``v_<change>`` (:func:`verdict`) for each of :data:`VARIANTS` and ``ours``' counts."""
    v = {f"v_{m.split('-')[1]}": verdict(compare, m) for m in VARIANTS}
    ref = summary[summary["method"] == "ours"]
    v["ours_counts"] = Md(", ".join(f"{r.skill} {r.successes}/{r.trials}"
                                    for r in ref.itertuples()))
    return v


def reason_counts(trials, meta: Mapping):
    """Trials per (skill, method) cell and check outcome ("success" first), in the sweep's
    cell order."""
    reasons = (trials[trials["applicable"]].groupby(["skill", "method"], sort=False)["reason"]
               .value_counts().unstack(fill_value=0))
    reasons = reasons[["success"] + sorted(c for c in reasons.columns if c != "success")
                      if "success" in reasons.columns else sorted(reasons.columns)]
    cells = [tuple(c) for c in meta["cells"]]
    return reasons.reindex([c for c in cells if c in reasons.index])


def plot_reasons(reasons):
    """Stacked bars of :func:`reason_counts` (grey: success)."""
    fig, ax = plt.subplots(figsize=(8.5, 0.22 * len(reasons) + 1.2))
    left = np.zeros(len(reasons))
    colors = plt.cm.tab10(np.linspace(0, 1, 10))
    for i, col in enumerate(reasons.columns):
        ax.barh(range(len(reasons)), reasons[col], left=left, label=col,
                color="0.8" if col == "success" else colors[i % 10])
        left += reasons[col].to_numpy()
    ax.set_yticks(range(len(reasons)), [f"{s}  {m}" for s, m in reasons.index], fontsize=7)
    ax.invert_yaxis()
    ax.set_xlabel("trials")
    ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.01, 1.0))
    ax.set_title("Outcome of every trial, by reason (grey: success)")
    fig.tight_layout()
    return fig


def press_table(trials):
    """Per variant on press_pcb: trials, successes, trials with a third press (a touch during
    the transfer between the two sites) and the worst press's distance from its site."""
    pcb = trials[(trials["skill"] == "press_pcb") & trials["applicable"]].copy()
    pcb["presses"] = [int(m.get("n_presses", 0)) for m in pcb["metrics"]]
    pcb["worst press off site [mm]"] = [max(m.get("press_site_dist_mm") or [np.nan])
                                        for m in pcb["metrics"]]
    return pcb.groupby("method", sort=False).agg(
        trials=("success", "size"), successes=("success", "sum"),
        **{"trials with a third press": ("presses", lambda n: int((n > 2).sum())),
           "worst press off site, median [mm]": ("worst press off site [mm]", "median"),
           "worst press off site, max [mm]": ("worst press off site [mm]", "max")})


def press_values(press) -> dict:
    """The variants with a third press, those without whose median worst press misses its
    site (beyond the scene's press-site tolerance), and ``ours``' worst press."""
    extra = press[press["trials with a third press"] > 0].index.tolist()
    off = press[(press["trials with a third press"] == 0)
                & (press["worst press off site, median [mm]"] > 1e3 * P.PCB_SITE_TOL)
                ].index.tolist()
    return {"pcb_extra": Md(", ".join(f"`{m}`" for m in extra) or "none"),
            "pcb_off": Md(", ".join(f"`{m}`" for m in off) or "none"),
            "pcb_ours_max": press.loc["ours", "worst press off site, max [mm]"]}


def plot_curves(trials, learning, colors: Mapping):
    """Success against N and M (top; star: Table I's value, i.e. ``ours``) and the fit of the
    attractor TP-HSMM (bottom: BIC and -2 log L per sample)."""
    fig, axes = plt.subplots(2, 2, figsize=(9, 6), sharey="row")
    for col, group in enumerate(("N", "M")):
        curve = ablations.curve_summary(trials, group)
        ax = axes[0, col]
        for skill, g in curve.groupby("skill", sort=False):
            ax.plot(g["value"], g["rate"], "o-", label=skill, color=colors[skill])
            ax.fill_between(g["value"], g["ci_low"], g["ci_high"], color=colors[skill],
                            alpha=0.15)
            ref = g[g["method"] == "ours"]
            ax.plot(ref["value"], ref["rate"], "*", ms=14, color=colors[skill])
        ax.set_ylim(-0.05, 1.05)
        ax.set_xlabel(f"{group} ({'components' if group == 'N' else 'demonstrations'})")
        ax.set_title(f"success vs {group} (star: Table I's {group}, i.e. ours)")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
        ax = axes[1, col]
        for skill, rows in ablations.learning_curve(learning, group).groupby("skill", sort=False):
            ax.plot(rows["value"], rows["bic"] / rows["n_samples"], "s-", color=colors[skill],
                    label=f"{skill}: BIC / n")
            ax.plot(rows["value"], -2 * rows["loglik_per_sample"], "x--", color=colors[skill],
                    label=f"{skill}: -2 log L / n")
        ax.set_xlabel(group)
        ax.set_title("fit of the attractor TP-HSMM (lower is better)")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
    axes[0, 0].set_ylabel("success rate")
    axes[1, 0].set_ylabel("per sample")
    fig.tight_layout()
    return fig


def curve_values(trials, learning) -> dict:
    """The N and M curves as text ("value -> successes/trials"), the curves that drop by
    :data:`CURVE_DROP` or more between neighbouring values, the N of lowest BIC per skill and
    the fits with components no demonstration visits."""
    v = {}
    for group in ("N", "M"):
        c = ablations.curve_summary(trials, group)
        v[f"{group}_curve"] = Md("; ".join(
            f"{s}: " + ", ".join(f"{int(val)} -> {k}/{n}" for val, k, n in
                                 zip(g["value"], g["successes"], g["trials"], strict=True))
            for s, g in c.groupby("skill", sort=False)))
    falls = []
    for group in ("N", "M"):
        for s, g in ablations.curve_summary(trials, group).groupby("skill", sort=False):
            g = g.sort_values("value")
            r = (g["successes"] / g["trials"]).to_numpy()
            if len(r) > 1 and np.min(np.diff(r)) <= -CURVE_DROP + 1e-9:
                falls.append(f"{s} in {group}")
    v["falls"] = Md(", ".join(falls) if falls else "none")
    best_bic = (ablations.learning_curve(learning, "N").sort_values("bic")
                .groupby("skill", sort=False).first())
    v["bic_best"] = Md(", ".join(f"{s}: N = {int(r.value)}" for s, r in best_bic.iterrows()))
    lrn = learning[learning["error"] == ""]
    unv = lrn[lrn["unvisited"] > 0]
    v["unvisited"] = Md(", ".join(f"{r.skill} {r.method} ({int(r.unvisited)})"
                                  for r in unv.itertuples()) or "none")
    return v


def learning_times(learning):
    """The learning records (without errors) of ``ours`` and the one-change variants."""
    lrn = learning[learning["error"] == ""]
    return lrn[lrn["group"].isin(["reference", *FIXED_GROUPS])]


def plot_learning_times(fixed, order: Sequence[str]):
    """Learning time per variant (attractor model and stiffness, mean over the skills); returns
    the figure and the total time per variant and skill."""
    pivot = fixed.pivot_table(index="method", columns="skill", values="learn_total_s")
    pivot = pivot.reindex([m for m in order if m in pivot.index])
    parts = fixed.groupby("method")[["learn_attractor_s", "learn_stiffness_s"]].mean().reindex(
        pivot.index)
    fig, ax = plt.subplots(figsize=(8, 3))
    ax.barh(parts.index, parts["learn_attractor_s"], label="attractor model (eq. 5 + EM)")
    ax.barh(parts.index, parts["learn_stiffness_s"], left=parts["learn_attractor_s"],
            label="stiffness (eqs. 6-7)")
    ax.invert_yaxis()
    ax.set_xlabel("learning time [s], mean over the skills")
    ax.legend(fontsize=8, loc="upper left", bbox_to_anchor=(1.01, 1.0))
    ax.set_title("Learning time per variant")
    fig.tight_layout()
    return fig, pivot


def learning_values(fixed) -> dict:
    """Mean learning times of ``ours`` and the variants the text names, the attractor model's
    EM on the two manifolds and whether the Riemannian one costs more (Sec. V-A.3)."""

    def mean_time(method, column="learn_total_s"):
        rows = fixed[fixed["method"] == method]
        return float(rows[column].mean()) if len(rows) else float("nan")

    v = {f"learn_{key}": mean_time(m)
         for key, m in (("ours", "ours"), ("fixed", "ours-fixedK"), ("single", "ours-singlepass"),
                        ("euclid", "ours-euclid"), ("paperobj", "ours-paperobj"))}
    em_r = mean_time("ours", "learn_attractor_s")
    em_e = mean_time("ours-euclid", "learn_attractor_s")
    v["em_riem"], v["em_euclid"] = em_r, em_e
    v["em_cmp"] = Md("more" if em_r > em_e else "less")
    v["em_paper"] = Md("as the paper says (Sec. V-A.3: the Riemannian formulation is \"often "
                       "more computationally expensive\")" if em_r > em_e else
                       "unlike the paper's remark (Sec. V-A.3) that the Riemannian formulation "
                       "is \"often more computationally expensive\"")
    return v


def objective_values(choice: Mapping) -> dict:
    """The text's values of :func:`lfd.eval.ablations.choose_objective`'s decision."""
    return {"obj_choice": Md(f"`{choice['choice']}`"), "obj_alpha": choice["alpha"],
            "obj_reason": Md(choice["reason"]),
            "obj_default": Md(f"`{choice['default_objective']}`"),
            "obj_wls": Md(f"{choice['default_successes']}/{choice['default_trials']}"),
            "obj_paper": Md(f"{choice['paper_successes']}/{choice['paper_trials']}"),
            "obj_agrees": Md("agrees with" if choice["choice"] == choice["default_objective"]
                             else "**does not agree** with")}


def stiffness_maxima(learning):
    """The largest learned eigenvalues (translational, rotational) of ``ours`` and
    ``ours-paperobj`` per skill."""
    lrn = learning[learning["error"] == ""]
    return lrn[lrn["method"].isin(["ours", "ours-paperobj"])].pivot_table(
        index="method", columns="skill", values=["K_trans_max", "K_rot_max"]).round(0)
