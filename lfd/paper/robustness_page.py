"""The book's page *Robustness*: success against the level of perception.

Every method is given the task frames as perceived (:meth:`lfd.sim.tasks.common.Task.frames`):
the true poses moved by a registration error drawn per trial at a named level of
:data:`lfd.sim.tasks.params.PERCEPTION` (``exact``, ``calibrated``, ``camera``, ``camera2x``). One
stored sweep per level (``data/results/robustness_<level>.csv|json``, written by ``lfd sweep
trials ... --perception <level>``) runs the same seeded scenes at that level: the perception
error has a stream of its own and its draws are standard normals scaled by the level, so the
scenes are the same at every level and one trial's error only grows in size from level to level
(common random numbers: the differences between levels are not scene noise).

This module reads the sweeps (:func:`load_robustness`; the directory is :data:`DIR_ENV` if set,
else ``data/results``), and makes the page's tables and figures: successes per skill x method x
level (:func:`success_table`, :func:`plot_success`, with Wilson intervals), the failure reasons
per level (:func:`failure_table`), success against the trial's own perceived-frame error
(:func:`error_bins`, :func:`plot_error_strip`), the check's measurement that names the tolerance
the error has to stay within (:data:`TOLERANCES`, :func:`tolerance_frame`,
:func:`plot_tolerance`), the levels (:func:`levels_table`) and one provenance line per sweep
(:func:`provenance_note`). :func:`robustness_values` gives the values and sentences the text
glues in, computed from the data so that the page stays true when the sweeps change.

The methods are those of the stored sweeps (in the order of :data:`METHOD_ORDER`, unknown ones
after it), never a fixed list.
"""

from __future__ import annotations

import math
import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np
import pandas as pd
from matplotlib.ticker import ScalarFormatter

from lfd.eval import sweeps
from lfd.paper import provenance as paper_provenance
from lfd.paper.glue import Md
from lfd.paper.tables import load_sweep, summarize
from lfd.sim.tasks import params as P

__all__ = ["SKILLS", "LEVELS", "SWEEP_PREFIX", "DIR_ENV", "SWEEP_METHODS", "SWEEP_TRIALS",
           "SWEEP_SEED", "SWEEP_SEED_DRAWN", "METHOD_ORDER", "METHOD_LABELS", "SKILL_LABELS",
           "COLLAPSE_DROP",
           "ERROR_BINS_MM", "Tolerance", "TOLERANCES", "RobustnessResults", "results_dir",
           "sweep_name", "sweep_command", "load_robustness", "methods_of", "method_label",
           "METHOD_COLORS", "OTHER_COLORS", "method_color",
           "level_sigma_mm", "summary_by_level", "success_table", "plot_success",
           "failure_table", "error_bins", "plot_error_strip", "tolerance_frame",
           "tolerance_table", "plot_tolerance", "levels_table", "provenance_note",
           "provenance_table", "collapses", "robustness_values"]

#: The four forceful skills of the paper's Table II, in its order.
SKILLS: tuple[str, ...] = ("press_pcb", "mount_gear", "insert_shaft", "slide_peg")
#: The perception levels, from none to the largest error (the order of ``PERCEPTION``).
LEVELS: tuple[str, ...] = tuple(P.PERCEPTION)
#: A level's sweep is ``<SWEEP_PREFIX><level>`` (``robustness_camera``).
SWEEP_PREFIX = "robustness_"
#: Environment variable naming the directory of the sweeps (default ``data/results``).
DIR_ENV = "LFD_ROBUSTNESS_DIR"
#: Methods, trials per cell and base seed of the command printed when a level's sweep is missing
#: and no other level's record says how the sweeps were run (the lead's choice of a fresh seed).
SWEEP_METHODS: tuple[str, ...] = ("pose", "replay", "paper", "ours", "manual")
SWEEP_TRIALS = 10
SWEEP_SEED = 1900148305
#: The date :data:`SWEEP_SEED` was drawn (``secrets.randbelow``, after the defaults were frozen).
SWEEP_SEED_DRAWN = "2026-12-22"
#: Order of the known methods in tables and legends.
METHOD_ORDER: tuple[str, ...] = ("pose", "pose-stiff", "replay", "paper", "ours", "manual")
#: Names of the known methods on the page (others are shown by their registry name).
METHOD_LABELS: dict[str, str] = {"pose": "pose-based", "pose-stiff": "pose-based (stiff)",
                                 "replay": "demo-replay", "paper": "paper (literal)",
                                 "ours": "ours (lfd)", "manual": "manual"}
#: The paper's names of the skills.
SKILL_LABELS: dict[str, str] = {"press_pcb": "Press-PCB", "mount_gear": "Mount-Gear",
                                "insert_shaft": "Insert-Shaft", "slide_peg": "Slide-Peg"}
#: A method "collapses" on a skill where its rate at some level is at least this much below its
#: rate with exact perception: the page asks where a method stops working, and with a few tens
#: of trials per cell a drop of a few trials is within the noise (Wilson half widths ~0.1-0.15).
COLLAPSE_DROP = 0.3
#: Edges [mm] of the bins of a trial's mean perceived-frame position error (:func:`error_bins`):
#: the tolerances of the mechanisms (1, 2, 3 mm, :data:`TOLERANCES`) are edges.
ERROR_BINS_MM: tuple[float, ...] = (0.0, 0.5, 1.0, 2.0, 3.0, 5.0, math.inf)
#: Colours of the known methods in the figures (the same on every panel and page's figure).
METHOD_COLORS: dict[str, str] = {"pose": "C1", "pose-stiff": "C8", "replay": "C2",
                                 "paper": "C4", "ours": "C0", "manual": "C3"}
#: Colours of other methods, in their order.
OTHER_COLORS = ("C5", "C6", "C7", "C9", "k")


@dataclass(frozen=True)
class Tolerance:
    """The check's measurement of a skill that a registration error uses up: ``metric`` (a key
    of the trial's ``metrics``; a list is reduced to its largest value, the worst press), the
    check's threshold on it ``tol_mm`` (``param``: its name in :mod:`lfd.sim.tasks.params`),
    the lateral error the mechanism absorbs ``margin_mm`` (``margin_param``) and what it is."""

    metric: str
    label: str
    tol_mm: float
    param: str
    margin_mm: float
    margin_param: str
    what: str


#: Per skill, the measurement of its check that names the tolerance (:mod:`lfd.sim.tasks.params`).
TOLERANCES: dict[str, Tolerance] = {
    "press_pcb": Tolerance("press_site_dist_mm", "worst press from its site [mm]",
                           1e3 * P.PCB_SITE_TOL, "PCB_SITE_TOL", 1e3 * P.PCB_SITE_TOL,
                           "PCB_SITE_TOL", "every press within this distance of a press site"),
    "mount_gear": Tolerance("key_lateral_mm", "key's lateral offset in the tunnel [mm]",
                            1e3 * 0.5 * P.TUNNEL_WIDTH, "TUNNEL_WIDTH / 2",
                            1e3 * 0.5 * (P.TUNNEL_WIDTH - P.GEAR_KEY_SIZE[0]),
                            "(TUNNEL_WIDTH - key) / 2", "the key's play on each side"),
    "insert_shaft": Tolerance("tip_radial_mm", "shaft tip from the hole's axis [mm]",
                              1e3 * P.HOLE_RADIUS, "HOLE_RADIUS",
                              1e3 * (P.HOLE_CHAMFER + P.HOLE_RADIUS - P.SHAFT_RADIUS),
                              "HOLE_CHAMFER + clearance", "the chamfer guides the tip in"),
    "slide_peg": Tolerance("peg_radial_mm", "peg axis from the shaft axis [mm]",
                           1e3 * P.PEG_ATTACH_TOL, "PEG_ATTACH_TOL", 1e3 * P.PEG_ATTACH_TOL,
                           "PEG_ATTACH_TOL", "peg around the shaft"),
}


@dataclass
class RobustnessResults:
    """The stored sweeps of the levels: ``trials`` (every level's per-trial rows, columns of
    :data:`lfd.eval.sweeps.TRIAL_COLUMNS` with the perception errors as floats, plus ``level``),
    ``meta`` (level -> the sweep's JSON record), ``levels`` (in :data:`LEVELS` order) and the
    directory ``dir`` they were read from."""

    trials: pd.DataFrame
    meta: dict = field(default_factory=dict)
    levels: tuple[str, ...] = ()
    dir: Path = Path(".")


def _repo_root() -> Path:
    return Path(__file__).resolve().parents[2]


def results_dir(path: str | os.PathLike | None = None) -> Path:
    """The directory of the sweeps: ``path``, else ``$LFD_ROBUSTNESS_DIR`` (:data:`DIR_ENV`),
    else ``data/results`` of the working directory if it exists, else the repository's (so a
    page run from ``book/`` finds it)."""
    if path is None:
        path = os.environ.get(DIR_ENV) or None
    if path is not None:
        return Path(path)
    cwd = Path(sweeps.DEFAULT_DIR)
    return cwd if cwd.is_dir() else _repo_root() / sweeps.DEFAULT_DIR


def sweep_name(level: str) -> str:
    """The file stem of a level's sweep (``robustness_camera``)."""
    return f"{SWEEP_PREFIX}{level}"


def sweep_command(level: str, skills: Sequence[str] = SKILLS,
                  methods: Sequence[str] = SWEEP_METHODS, trials: int = SWEEP_TRIALS,
                  seed: int = SWEEP_SEED, results_dir: str | os.PathLike | None = None,
                  seed_drawn: str | None = SWEEP_SEED_DRAWN) -> str:
    """The command (from the repository root) that writes a level's sweep, with ``--jobs 2``
    (``seed_drawn`` None: a tuning seed, ``--tuning``)."""
    return sweeps.sweep_command(sweep_name(level), skills, methods, trials, seed, results_dir,
                                seed_drawn=seed_drawn, perception=level) + " --jobs 2"


def _command_like(level: str, metas: Mapping[str, Mapping], d: Path | None) -> str:
    """The command of a missing level: that of a stored level's record with the level swapped
    (same skills, methods, trials, seed), else the defaults of :func:`sweep_command`; no
    ``--dir`` for the repository's ``data/results``."""
    if d == Path(sweeps.DEFAULT_DIR) or d.resolve() == (_repo_root() / sweeps.DEFAULT_DIR
                                                       ).resolve():
        d = None
    for meta in metas.values():
        if all(k in meta for k in ("skills", "methods", "trials", "seed")):
            drawn = (meta.get("provenance") or {}).get("seed_drawn")
            return sweep_command(level, meta["skills"], meta["methods"], meta["trials"],
                                 meta["seed"], d, seed_drawn=drawn)
    return sweep_command(level, results_dir=d)


def load_robustness(path: str | os.PathLike | None = None,
                    levels: Sequence[str] = LEVELS) -> RobustnessResults:
    """Read the sweep of every level (:func:`results_dir` finds them).

    Raises :class:`FileNotFoundError` naming every missing file and the command that writes it,
    and :class:`ValueError` if a sweep's trials were run at another level than its name says.
    """
    d = results_dir(path)
    present = {lv: d / sweep_name(lv) for lv in levels}
    missing = [lv for lv, stem in present.items()
               if not (stem.with_suffix(".csv").exists() and stem.with_suffix(".json").exists())]
    metas = {lv: load_sweep(sweep_name(lv), d)[1] for lv in levels if lv not in missing}
    if missing:
        lines = [f"  {present[lv]}.csv|json: {_command_like(lv, metas, d)}" for lv in missing]
        raise FileNotFoundError(
            "missing robustness sweep(s); the book reads them, it does not run them. Write each "
            f"from the repository root (or set ${DIR_ENV} to a directory holding them):\n"
            + "\n".join(lines))
    frames = []
    for lv in levels:
        df, _ = load_sweep(sweep_name(lv), d)
        got = set(df["perception"].astype(str)) - {""}
        if got and got != {lv}:
            raise ValueError(f"{present[lv]}.csv holds trials at perception {sorted(got)}, "
                             f"not {lv!r}")
        frames.append(df.assign(level=lv))
    trials = pd.concat(frames, ignore_index=True)
    for c in ("perception_pos_mm", "perception_yaw_deg"):
        trials[c] = pd.to_numeric(trials[c], errors="coerce")
    return RobustnessResults(trials, metas, tuple(levels), d)


def methods_of(trials) -> list[str]:
    """The methods of the sweeps: the known ones in :data:`METHOD_ORDER`, then the others in
    order of appearance."""
    seen = list(dict.fromkeys(trials["method"]))
    return [m for m in METHOD_ORDER if m in seen] + [m for m in seen if m not in METHOD_ORDER]


def method_label(method: str) -> str:
    """The page's name of a method (:data:`METHOD_LABELS`, else its registry name)."""
    return METHOD_LABELS.get(method, method)


def method_color(method: str, methods: Sequence[str]) -> str:
    """The colour of a method: :data:`METHOD_COLORS`, else the next of :data:`OTHER_COLORS`
    by its place among the unknown ones of ``methods``."""
    if method in METHOD_COLORS:
        return METHOD_COLORS[method]
    others = [m for m in methods if m not in METHOD_COLORS]
    return OTHER_COLORS[others.index(method) % len(OTHER_COLORS)]


def _skills_of(trials) -> list[str]:
    seen = list(dict.fromkeys(trials["skill"]))
    return [s for s in SKILLS if s in seen] + [s for s in seen if s not in SKILLS]


def level_sigma_mm(level: str) -> float:
    """A level's horizontal standard deviation per axis [mm] (the figure's x axis)."""
    return 1e3 * P.perception_level(level).sigma_xy


def summary_by_level(trials) -> pd.DataFrame:
    """:func:`lfd.paper.tables.summarize` of each level's trials, stacked, with ``level`` and
    its ``sigma_mm``; cells where the method does not apply are kept (``successes`` <NA>)."""
    parts = []
    for lv in dict.fromkeys(trials["level"]):
        s = summarize(trials[trials["level"] == lv])
        parts.append(s.assign(level=lv, sigma_mm=level_sigma_mm(lv)))
    return pd.concat(parts, ignore_index=True)


def _levels(summary) -> list[str]:
    seen = list(dict.fromkeys(summary["level"]))
    return [lv for lv in LEVELS if lv in seen] + [lv for lv in seen if lv not in LEVELS]


def _pivot(summary, value) -> pd.DataFrame:
    """Rows (skill, method label), one column per level, ``value(row)`` per cell."""
    levels, rows, index = _levels(summary), [], []
    for skill in _skills_of(summary):
        for m in methods_of(summary):
            cells = {}
            for lv in levels:
                r = summary[(summary["skill"] == skill) & (summary["method"] == m)
                            & (summary["level"] == lv)]
                cells[lv] = "" if r.empty else value(r.iloc[0])
            if any(cells.values()):
                index.append((SKILL_LABELS.get(skill, skill), method_label(m)))
                rows.append(cells)
    out = pd.DataFrame(rows, index=pd.MultiIndex.from_tuples(index, names=["skill", "method"]))
    return out[levels]


def _na(row) -> bool:
    return bool(pd.isna(row["successes"]))


def success_table(summary) -> pd.DataFrame:
    """Successes/trials per (skill, method) and level ("N/A" where the method does not apply)."""
    return _pivot(summary, lambda r: "N/A" if _na(r)
                  else f"{int(r['successes'])}/{int(r['trials'])}")


def failure_table(summary) -> pd.DataFrame:
    """The check's failure reasons per (skill, method) and level (``reason count, ...``; ``-``
    if every trial succeeded)."""
    def text(r):
        if _na(r):
            return "N/A"
        f = str(r["failures"])
        return ", ".join(p.replace(":", " ") for p in f.split(";")) if f else "-"
    return _pivot(summary, text)


def plot_success(summary):
    """One panel per skill: success rate with its Wilson 95 % interval against the level's
    horizontal sigma, one line per method; the level names on the top axis."""
    skills, methods = _skills_of(summary), methods_of(summary)
    fig, axes = plt.subplots(1, len(skills), figsize=(3.3 * len(skills), 3.6), sharey=True,
                             squeeze=False)
    levels = _levels(summary)
    xs = [level_sigma_mm(lv) for lv in levels]
    dx = 0.012 * (max(xs) or 1.0)
    for ax, skill in zip(axes[0], skills, strict=True):
        for j, m in enumerate(methods):
            c = summary[(summary["skill"] == skill) & (summary["method"] == m)
                        & summary["successes"].notna()].copy()
            if c.empty:
                continue
            c = c.sort_values("sigma_mm")
            x = c["sigma_mm"] + (j - (len(methods) - 1) / 2) * dx  # bars side by side
            ax.errorbar(x, c["rate"], yerr=[c["rate"] - c["ci_low"], c["ci_high"] - c["rate"]],
                        marker="o", ms=4, capsize=2, lw=1.3, elinewidth=0.8, alpha=0.85,
                        color=method_color(m, methods), label=method_label(m))
        ax.set_ylim(-0.05, 1.05)
        ax.set_xlabel("perception sigma per axis [mm]")
        ax.set_title(SKILL_LABELS.get(skill, skill))
        ax.grid(alpha=0.3)
        top = ax.secondary_xaxis("top")
        top.set_xticks(xs, levels, fontsize=7, rotation=90)  # exact, calibrated: 0.3 mm apart
    axes[0, 0].set_ylabel("success rate")
    axes[0, -1].legend(loc="upper left", bbox_to_anchor=(1.02, 1.0), fontsize=8, frameon=False)
    fig.tight_layout()
    return fig


def error_bins(trials, bins: Sequence[float] = ERROR_BINS_MM) -> pd.DataFrame:
    """Success per (skill, method) in bins of the trial's mean perceived-frame position error
    ``perception_pos_mm`` (all levels pooled: the error, not the level's name, is what the
    robot meets): ``"k/n"`` per bin, empty where no trial fell."""
    t = trials[trials["applicable"].astype(bool) & trials["perception_pos_mm"].notna()].copy()
    names = [f"{a:g}-{b:g} mm" if math.isfinite(b) else f">= {a:g} mm"
             for a, b in zip(bins[:-1], bins[1:], strict=True)]
    t["bin"] = pd.cut(t["perception_pos_mm"], list(bins), right=False, labels=names)
    rows, index = [], []
    for skill in _skills_of(t):
        for m in methods_of(t):
            g = t[(t["skill"] == skill) & (t["method"] == m)]
            if g.empty:
                continue
            k = g.groupby("bin", observed=False)["success"].agg(["sum", "count"])
            rows.append({b: f"{int(k.loc[b, 'sum'])}/{int(k.loc[b, 'count'])}"
                         if k.loc[b, "count"] else "" for b in names})
            index.append((SKILL_LABELS.get(skill, skill), method_label(m)))
    out = pd.DataFrame(rows, index=pd.MultiIndex.from_tuples(index, names=["skill", "method"]))
    return out[[b for b in names if (out[b] != "").any()]]


def plot_error_strip(trials):
    """One panel per skill: every trial at its perceived-frame position error (x) and its
    method (row, jittered), filled = success, open = failure."""
    skills, methods = _skills_of(trials), methods_of(trials)
    t = trials[trials["applicable"].astype(bool)]
    fig, axes = plt.subplots(1, len(skills), figsize=(3.3 * len(skills), 0.5 * len(methods) + 2),
                             sharey=True, squeeze=False)
    rng = np.random.default_rng(0)  # jitter of the rows only: where a point is drawn
    for ax, skill in zip(axes[0], skills, strict=True):
        for j, m in enumerate(methods):
            g = t[(t["skill"] == skill) & (t["method"] == m)]
            if g.empty:
                continue
            y = j + rng.uniform(-0.25, 0.25, len(g))
            ok = g["success"].astype(bool).to_numpy()
            c = method_color(m, methods)
            ax.scatter(g["perception_pos_mm"][ok], y[ok], s=14, c=c)
            ax.scatter(g["perception_pos_mm"][~ok], y[~ok], s=14, facecolors="none",
                       edgecolors=c)
        tol = TOLERANCES.get(skill)
        if tol is not None:
            ax.axvline(tol.margin_mm, color="k", lw=0.8, ls=":")
        ax.set_title(SKILL_LABELS.get(skill, skill))
        ax.set_xlabel("perceived-frame error [mm]")
        ax.grid(alpha=0.3)
    axes[0, 0].set_yticks(range(len(methods)), [method_label(m) for m in methods])
    fig.suptitle("each trial: filled = success, open = failure; dotted: the mechanism's "
                 "margin", fontsize=9)
    fig.tight_layout()
    return fig


def _metric(metrics, key: str) -> float:
    v = metrics.get(key) if isinstance(metrics, Mapping) else None
    if isinstance(v, (list, tuple)):
        v = max(v) if v else None
    return float("nan") if v is None else float(v)


def tolerance_frame(trials) -> pd.DataFrame:
    """The trials of the skills of :data:`TOLERANCES` with ``tol_metric_mm`` (the check's
    measurement, absolute; the worst press of Press-PCB), ``tol_mm`` and ``margin_mm``."""
    t = trials[trials["skill"].isin(list(TOLERANCES)) & trials["applicable"].astype(bool)].copy()
    t["tol_metric_mm"] = [abs(_metric(mx, TOLERANCES[s].metric))
                          for s, mx in zip(t["skill"], t["metrics"], strict=True)]
    t["tol_mm"] = [TOLERANCES[s].tol_mm for s in t["skill"]]
    t["margin_mm"] = [TOLERANCES[s].margin_mm for s in t["skill"]]
    return t


def tolerance_table(trials) -> pd.DataFrame:
    """Per skill the measurement, the check's threshold and the mechanism's margin (mm, with
    their names in :mod:`lfd.sim.tasks.params`), and per level the median measurement of the
    failed trials ("-" if none failed)."""
    t = tolerance_frame(trials)
    rows = []
    for skill in [s for s in _skills_of(trials) if s in TOLERANCES]:
        tol = TOLERANCES[skill]
        row = {"skill": SKILL_LABELS[skill], "measurement": f"{tol.metric}: {tol.label}",
               "threshold [mm]": f"{tol.tol_mm:.1f} ({tol.param})",
               "margin [mm]": f"{tol.margin_mm:.1f} ({tol.margin_param}: {tol.what})"}
        for lv in _levels(t):
            f = t[(t["skill"] == skill) & (t["level"] == lv) & ~t["success"].astype(bool)]
            v = f["tol_metric_mm"].dropna()
            row[f"{lv}: failed, median"] = f"{v.median():.2f}" if len(v) else "-"
        rows.append(row)
    return pd.DataFrame(rows).set_index("skill")


def plot_tolerance(trials):
    """One panel per skill: the check's measurement against the trial's perceived-frame error,
    filled = success, open = failure, colour = method; dashed: the check's threshold, dotted:
    the mechanism's margin where it differs."""
    t = tolerance_frame(trials)
    skills, methods = [s for s in _skills_of(t)], methods_of(t)
    fig, axes = plt.subplots(1, len(skills), figsize=(3.3 * len(skills), 3.4), squeeze=False)
    for ax, skill in zip(axes[0], skills, strict=True):
        for m in methods:
            g = t[(t["skill"] == skill) & (t["method"] == m)]
            if g.empty:
                continue
            ok = g["success"].astype(bool).to_numpy()
            c = method_color(m, methods)
            ax.scatter(g["perception_pos_mm"][ok], g["tol_metric_mm"][ok], s=14, c=c,
                       label=method_label(m))
            ax.scatter(g["perception_pos_mm"][~ok], g["tol_metric_mm"][~ok], s=14,
                       facecolors="none", edgecolors=c)
        tol = TOLERANCES[skill]
        ax.axhline(tol.tol_mm, color="k", lw=0.8, ls="--")
        if not math.isclose(tol.margin_mm, tol.tol_mm):
            ax.axhline(tol.margin_mm, color="k", lw=0.8, ls=":")
        ax.set_yscale("symlog", linthresh=1.0)  # linear below 1 mm: stray presses far off
        ax.yaxis.set_major_formatter(ScalarFormatter())
        ax.set_ylim(bottom=0.0)
        ax.set_title(SKILL_LABELS[skill])
        ax.set_xlabel("perceived-frame error [mm]")
        ax.set_ylabel(tol.label, fontsize=8)
        ax.grid(alpha=0.3)
    axes[0, -1].legend(loc="upper left", bbox_to_anchor=(1.02, 1.0), fontsize=8, frameon=False)
    fig.tight_layout()
    return fig


def levels_table() -> pd.DataFrame:
    """The perception levels of :data:`lfd.sim.tasks.params.PERCEPTION`: sigmas in mm and deg,
    and the source of the numbers."""
    return pd.DataFrame([{"level": lv.name, "sigma x, y [mm]": 1e3 * lv.sigma_xy,
                          "sigma z [mm]": 1e3 * lv.sigma_z,
                          "sigma yaw [deg]": float(np.degrees(lv.sigma_yaw)),
                          "source": lv.source} for lv in P.PERCEPTION.values()]
                        ).set_index("level")


def provenance_note(meta: Mapping) -> str:
    """Where a level's sweep comes from and whether lfd has changed since
    (:func:`lfd.paper.provenance.provenance_note`, as plain text for a table cell), with its
    trials per cell."""
    note = str(paper_provenance.provenance_note(meta)).replace("**", "").replace("`", "")
    return f"{note} {meta.get('trials', '?')} trials per cell."


def provenance_table(res: RobustnessResults) -> pd.DataFrame:
    """One provenance line per level's sweep (:func:`provenance_note`), its file and the
    command that wrote it."""
    return pd.DataFrame([{"level": lv, "sweep": f"{sweep_name(lv)}.csv|json",
                          "provenance": provenance_note(res.meta[lv]),
                          "command": res.meta[lv].get("command", "?")} for lv in res.levels]
                        ).set_index("level")


def _cell(summary, skill, method, level):
    r = summary[(summary["skill"] == skill) & (summary["method"] == method)
                & (summary["level"] == level)]
    return None if r.empty or _na(r.iloc[0]) else r.iloc[0]


def collapses(summary, drop: float = COLLAPSE_DROP) -> list[dict]:
    """The (skill, method) cells whose rate at some level is at least ``drop`` below their rate
    with the first level (``exact``): the first such level, its rate and the reference rate."""
    levels, out = _levels(summary), []
    for skill in _skills_of(summary):
        for m in methods_of(summary):
            ref = _cell(summary, skill, m, levels[0])
            if ref is None:
                continue
            for lv in levels[1:]:
                r = _cell(summary, skill, m, lv)
                if r is not None and r["rate"] <= ref["rate"] - drop:
                    out.append({"skill": skill, "method": m, "level": lv, "ref": ref, "at": r})
                    break
    return out


def _count(r) -> str:
    return f"{int(r['successes'])}/{int(r['trials'])}"


def _why(trials, skill: str, method: str, level: str) -> str:
    """Why a cell fails at a level: its failure reasons, the perceived-frame error of its failed
    and successful trials, and the check's measurement of the failed ones against the
    mechanism's margin (:class:`Tolerance`)."""
    g = trials[(trials["skill"] == skill) & (trials["method"] == method)
               & (trials["level"] == level) & trials["applicable"].astype(bool)]
    ok = g["success"].astype(bool)
    fails = g.loc[~ok, "reason"].value_counts()
    text = ", ".join(f"`{r}` {c}" for r, c in fails.items()) or "none"
    err_f, err_s = g.loc[~ok, "perception_pos_mm"].median(), g.loc[ok, "perception_pos_mm"].median()
    text += f"; frame error of the failed trials {err_f:.1f} mm (median)"
    if ok.any():
        text += f", of the successful {err_s:.1f} mm"
    tol = TOLERANCES.get(skill)
    if tol is not None:
        v = tolerance_frame(g[~ok])["tol_metric_mm"].dropna()
        if len(v):
            n_out = int((v > tol.margin_mm).sum())
            text += (f"; `{tol.metric}` of the failed trials {v.median():.1f} mm (median), "
                     f"{n_out} of {len(v)} beyond the margin {tol.margin_mm:.1f} mm "
                     f"(`{tol.margin_param}`)")
    return text


def robustness_values(res: RobustnessResults, summary) -> dict:
    """The text's values: trials per cell, the levels' sigmas (``<level>_xy_mm``,
    ``<level>_yaw``, the rms length of the position error ``<level>_rms_mm``), the tolerances
    (``<skill>_tol_mm``, ``<skill>_margin_mm``; the smallest margin ``tightest_skill``,
    ``tightest_mm``), per method the pooled counts at the first and last level
    (``<m>_first_k``, ``_first_n``, ``<m>_last_k``, ``_last_n``; ``-`` in names becomes ``_``),
    ``collapse_text`` (a Markdown list, per collapsing cell: its counts and why, :func:`_why`),
    ``holds_text`` (the methods that never collapse, with their pooled counts at the first and
    last level: a method that never works does not collapse either) and ``n_collapses``."""
    trials, levels = res.trials, _levels(summary)
    ns = sorted({int(n) for n in summary.loc[summary["successes"].notna(), "trials"]})
    v = {"n_trials": Md("/".join(str(n) for n in ns)), "first_level": Md(f"`{levels[0]}`"),
         "last_level": Md(f"`{levels[-1]}`"), "drop_pct": 100 * COLLAPSE_DROP}
    for lv in P.PERCEPTION.values():
        v[f"{lv.name}_xy_mm"] = 1e3 * lv.sigma_xy
        v[f"{lv.name}_yaw"] = float(np.degrees(lv.sigma_yaw))
        # the rms length of a frame's position error (dx, dy, dz)
        v[f"{lv.name}_rms_mm"] = 1e3 * math.sqrt(2 * lv.sigma_xy ** 2 + lv.sigma_z ** 2)
    for skill, tol in TOLERANCES.items():
        v[f"{skill}_tol_mm"], v[f"{skill}_margin_mm"] = tol.tol_mm, tol.margin_mm
    tight = min(TOLERANCES, key=lambda k: TOLERANCES[k].margin_mm)
    v["tightest_skill"], v["tightest_mm"] = Md(SKILL_LABELS[tight]), TOLERANCES[tight].margin_mm
    for m in methods_of(summary):
        for tag, lv in (("first", levels[0]), ("last", levels[-1])):
            s = summary[(summary["method"] == m) & (summary["level"] == lv)
                        & summary["successes"].notna()]
            key = m.replace("-", "_")
            v[f"{key}_{tag}_k"], v[f"{key}_{tag}_n"] = int(s["successes"].sum()), int(
                s["trials"].sum())
    cols = collapses(summary)
    lines = [f"- **{SKILL_LABELS.get(c['skill'], c['skill'])}, {method_label(c['method'])}**: "
             f"{_count(c['ref'])} at `{levels[0]}`, {_count(c['at'])} at `{c['level']}`; "
             f"failures there: {_why(trials, c['skill'], c['method'], c['level'])}."
             for c in cols]
    v["collapse_text"] = Md("\n".join(lines) or "- none: no method loses "
                            f"{100 * COLLAPSE_DROP:.0f} points of success at any level.")
    v["n_collapses"] = len(cols)
    fallen = {c["method"] for c in cols}
    holds = [f"{method_label(m)} ({v[m.replace('-', '_') + '_first_k']}/"
             f"{v[m.replace('-', '_') + '_first_n']} at `{levels[0]}`, "
             f"{v[m.replace('-', '_') + '_last_k']}/{v[m.replace('-', '_') + '_last_n']} at "
             f"`{levels[-1]}`)" for m in methods_of(summary) if m not in fallen]
    v["holds_text"] = Md(", ".join(holds) if holds else "none")
    return v
