"""The book's page *A robot that is not its model*: the plant levels, what they do to each
method, and the compensation inside ``ours``.

The simulated robot (the *plant*, MuJoCo) differs from the controller's model (Pinocchio) by the
levels of :data:`lfd.sim.tasks.params.PLANT`: ``ideal`` (the model itself), ``identified`` (the
joint friction, stiction and inertial errors of an identified Panda; the default of every page)
and ``identified2x`` (twice the friction). This module

* measures the impedance controller's own tracking error at each level in the empty workcell
  (:func:`tracking_frame`, :func:`tracking_summary`, :func:`plot_tracking`; the Fig. 4 page),
  from :func:`lfd.sim.tracking.tracking_error`: the controller alone, no skill, no integral;
* reads the stored sweeps of the plant levels (:func:`load_plant`): ``plant_ideal`` and
  ``plant_identified2x``, and for ``identified`` the Robustness page's ``robustness_calibrated``
  (the same base seed and perception, so the same scenes: one sweep, not two), and the sweep of
  the compensation candidates at ``identified`` (``plant_candidates``: ``ours`` without the
  wrench-balance integral, with a position integral instead, with the wrench integral only at
  rest);
* runs one trial of a skill with and without the integral (:func:`example_runs`,
  :func:`plot_example`) to show what the integral does over time;
* gives the page's glued values (:func:`robot_model_values`), computed from the data.

The methods and levels are those found in the stored sweeps (in the order of
:data:`lfd.paper.robustness_page.METHOD_ORDER` and :data:`LEVELS`), never a fixed list.
"""

from __future__ import annotations

import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np
import pandas as pd

from lfd.eval.methods import COMPENSATION_CANDIDATES, CONFIGS, run_skill_method
from lfd.eval.trials import trial_seed
from lfd.execution import ExecutionConfig
from lfd.paper import robustness_page as R
from lfd.paper.glue import Md
from lfd.paper.tables import load_sweep, summarize
from lfd.sim.tasks import make
from lfd.sim.tasks import params as P

__all__ = ["LEVELS", "PLANT_SWEEPS", "CANDIDATES_SWEEP", "CANDIDATES", "DIR_ENV",
           "TRACKING_SEEDS", "PlantResults", "levels_table", "tracking_frame",
           "tracking_summary", "plot_tracking", "load_plant", "summary_by_plant",
           "plot_success", "candidates_summary", "candidates_table", "example_runs",
           "plot_example", "robot_model_values", "provenance_table"]

#: The plant levels, from the model itself to twice the identified friction.
LEVELS: tuple[str, ...] = tuple(P.PLANT)
#: The stored sweep of each level (``identified`` is the Robustness page's calibrated level:
#: the same scenes at the default plant).
PLANT_SWEEPS: dict[str, str] = {"ideal": "plant_ideal", "identified": "robustness_calibrated",
                                "identified2x": "plant_identified2x"}
#: The sweep of the compensation candidates at the identified plant.
CANDIDATES_SWEEP = "plant_candidates"
#: The candidates in the page's order (``ours`` is the chosen one: the wrench integral).
CANDIDATES: tuple[str, ...] = ("ours", "ours-nowrench", "ours-track", "ours-wrenchstatic")
CANDIDATE_LABELS: dict[str, str] = {
    "ours": "ours (wrench-balance integral)", "ours-nowrench": "no compensation",
    "ours-track": "free-motion position integral", "ours-wrenchstatic": "wrench integral at rest"}
#: Environment variable naming the directory of the sweeps (default ``data/results``).
DIR_ENV = "LFD_PLANT_DIR"
#: Plant seeds of the tracking measurement (each draws the model's errors anew).
TRACKING_SEEDS: tuple[int, ...] = tuple(range(8))
#: The tracking measurement's columns and their labels.
TRACKING_COLUMNS: dict[str, str] = {
    "free_mm": "free motion, at rest",
    "free_peak_mm": "free motion, largest during the move",
    "contact_lateral_mm": "in contact, lateral",
    "contact_force_mm": "in contact, force error as an offset"}


def levels_table() -> pd.DataFrame:
    """The plant levels of :data:`lfd.sim.tasks.params.PLANT` with their numbers and source."""
    return pd.DataFrame([{"level": lv.name, "friction x identified": lv.friction_scale,
                          "stiction x Coulomb": lv.stiction,
                          "controller's friction model x": lv.compensation,
                          "its error (sd)": lv.sigma_friction_model,
                          "mass error (sd)": lv.sigma_mass,
                          "centre error (sd) [mm]": 1e3 * lv.sigma_com,
                          "source": lv.source} for lv in P.PLANT.values()]).set_index("level")


# ------------------------------------------------------------------------------------------
# The controller's tracking error (Fig. 4 page)
# ------------------------------------------------------------------------------------------
def tracking_frame(levels: Sequence[str] = LEVELS,
                   seeds: Sequence[int] = TRACKING_SEEDS) -> pd.DataFrame:
    """:func:`lfd.sim.tracking.tracking_error` for every level and plant seed (one row each)."""
    from lfd.sim.tracking import tracking_error  # deferred: runs the simulation

    return pd.DataFrame([tracking_error(lv, int(s)) for lv in levels for s in seeds])


def tracking_summary(frame: pd.DataFrame) -> pd.DataFrame:
    """Mean and standard deviation over the seeds of each error [mm], one row per level."""
    g = frame.groupby("plant", sort=False)[list(TRACKING_COLUMNS)]
    out = pd.concat({"mean": g.mean(), "sd": g.std(ddof=1)}, axis=1).swaplevel(axis=1)
    return out[[(c, s) for c in TRACKING_COLUMNS for s in ("mean", "sd")]].round(2)


def plot_tracking(frame: pd.DataFrame):
    """One panel per error: each seed's value (dots) and the mean (bar) per level."""
    cols = list(TRACKING_COLUMNS)
    fig, axes = plt.subplots(1, len(cols), figsize=(3.2 * len(cols), 3.2), squeeze=False)
    levels = list(dict.fromkeys(frame["plant"]))
    rng = np.random.default_rng(0)  # horizontal jitter of the dots only
    for ax, c in zip(axes[0], cols, strict=True):
        for i, lv in enumerate(levels):
            v = np.abs(frame.loc[frame["plant"] == lv, c].to_numpy(float))
            ax.bar(i, v.mean(), color=f"C{i}", alpha=0.35, width=0.6)
            ax.plot(i + rng.uniform(-0.15, 0.15, len(v)), v, "o", ms=3, color=f"C{i}")
        ax.set_xticks(range(len(levels)), levels, fontsize=8)
        ax.set_title(TRACKING_COLUMNS[c], fontsize=9)
        ax.grid(alpha=0.3, axis="y")
    axes[0, 0].set_ylabel("|error| [mm]")
    fig.tight_layout()
    return fig


# ------------------------------------------------------------------------------------------
# The stored sweeps
# ------------------------------------------------------------------------------------------
@dataclass
class PlantResults:
    """``trials`` (every level's per-trial rows plus ``level``), ``candidates`` (the candidates'
    rows at ``identified``, with ``ours`` from the identified sweep), ``meta`` (sweep name -> its
    JSON record) and ``dir``."""

    trials: pd.DataFrame
    candidates: pd.DataFrame
    meta: dict = field(default_factory=dict)
    dir: Path = Path(".")


def _results_dir(path) -> Path:
    if path is not None:
        return Path(path)
    if os.environ.get(DIR_ENV):
        return Path(os.environ[DIR_ENV])
    return R.results_dir(None)


def load_plant(path: str | os.PathLike | None = None) -> PlantResults:
    """Read the plant sweeps (:data:`PLANT_SWEEPS`) and the candidates' (:data:`CANDIDATES_SWEEP`)
    from ``path`` (default ``$LFD_PLANT_DIR``, else the Robustness page's directory).

    Raises :class:`FileNotFoundError` naming every missing sweep (each is a command of the
    noxfile's ``SWEEPS``), and :class:`ValueError` if a sweep ran at another plant than its
    level."""
    d = _results_dir(path)
    names = [*PLANT_SWEEPS.values(), CANDIDATES_SWEEP]
    missing = [n for n in names
               if not ((d / f"{n}.csv").exists() and (d / f"{n}.json").exists())]
    if missing:
        raise FileNotFoundError(
            f"missing plant sweep(s) in {d}: {', '.join(missing)}; the book reads them, it does "
            "not run them: run their commands of the noxfile's SWEEPS (nox -s sweeps) or set "
            f"${DIR_ENV} to a directory holding them")
    meta, frames = {}, []
    for level, name in PLANT_SWEEPS.items():
        df, meta[name] = load_sweep(name, d)
        got = set(df["plant"].astype(str)) - {""}
        if got != {level}:
            raise ValueError(f"{d / name}.csv holds trials on plant {sorted(got)}, not {level!r}")
        frames.append(df.assign(level=level))
    trials = pd.concat(frames, ignore_index=True)
    cand, meta[CANDIDATES_SWEEP] = load_sweep(CANDIDATES_SWEEP, d)
    ident = trials[(trials["level"] == "identified") & (trials["method"] == "ours")]
    candidates = pd.concat([ident.drop(columns="level"), cand], ignore_index=True)
    return PlantResults(trials, candidates, meta, d)


def summary_by_plant(trials: pd.DataFrame) -> pd.DataFrame:
    """:func:`lfd.paper.tables.summarize` per level, stacked, with ``level`` (the Robustness
    page's tables, :func:`lfd.paper.robustness_page.success_table` and ``failure_table``, read
    it as they read a perception level)."""
    parts = [summarize(trials[trials["level"] == lv]).assign(level=lv)
             for lv in dict.fromkeys(trials["level"])]
    return pd.concat(parts, ignore_index=True)


def plot_success(summary: pd.DataFrame):
    """One panel per skill: success rate and its Wilson 95 % interval per plant level, one line
    per method."""
    skills = [s for s in R.SKILLS if s in set(summary["skill"])]
    methods = R.methods_of(summary)
    levels = [lv for lv in LEVELS if lv in set(summary["level"])]
    fig, axes = plt.subplots(1, len(skills), figsize=(3.3 * len(skills), 3.4), sharey=True,
                             squeeze=False)
    for ax, skill in zip(axes[0], skills, strict=True):
        for j, m in enumerate(methods):
            c = summary[(summary["skill"] == skill) & (summary["method"] == m)
                        & summary["successes"].notna()]
            if c.empty:
                continue
            c = c.set_index("level").reindex(levels).dropna(subset=["rate"])
            x = np.array([levels.index(lv) for lv in c.index]) + 0.06 * (j - len(methods) / 2)
            ax.errorbar(x, c["rate"], yerr=[c["rate"] - c["ci_low"], c["ci_high"] - c["rate"]],
                        marker="o", ms=4, capsize=2, lw=1.3, elinewidth=0.8, alpha=0.85,
                        color=R.method_color(m, methods), label=R.method_label(m))
        ax.set_xticks(range(len(levels)), levels, fontsize=8)
        ax.set_ylim(-0.05, 1.05)
        ax.set_title(R.SKILL_LABELS.get(skill, skill))
        ax.grid(alpha=0.3)
    axes[0, 0].set_ylabel("success rate")
    axes[0, -1].legend(loc="upper left", bbox_to_anchor=(1.02, 1.0), fontsize=8, frameon=False)
    fig.tight_layout()
    return fig


def candidates_summary(res: PlantResults) -> pd.DataFrame:
    """:func:`lfd.paper.tables.summarize` of the candidates at the identified plant."""
    return summarize(res.candidates)


def candidates_table(summary: pd.DataFrame) -> pd.DataFrame:
    """Successes/trials [Wilson 95 %] and failure reasons per candidate (rows) and skill."""
    rows = {}
    for m in [c for c in CANDIDATES if c in set(summary["method"])]:
        cells = {}
        for skill in [s for s in R.SKILLS if s in set(summary["skill"])]:
            r = summary[(summary["skill"] == skill) & (summary["method"] == m)]
            if r.empty:
                continue
            r = r.iloc[0]
            fails = str(r["failures"]).replace(":", " ").replace(";", ", ")
            cells[R.SKILL_LABELS.get(skill, skill)] = (
                f"{int(r['successes'])}/{int(r['trials'])} "
                f"[{r['ci_low']:.2f}, {r['ci_high']:.2f}]" + (f" ({fails})" if fails else ""))
        rows[CANDIDATE_LABELS.get(m, m)] = cells
    return pd.DataFrame(rows).T


# ------------------------------------------------------------------------------------------
# One trial with and without the integral
# ------------------------------------------------------------------------------------------
def example_runs(skill: str = "press_pcb", seed: int = 3, plant: str = "identified",
                 methods: Sequence[str] = ("ours", "ours-nowrench")) -> dict:
    """Run ``skill`` on trial 0 of base seed ``seed`` (a tuning seed by default) at ``plant``
    once per method; returns method -> ``{"trace", "success", "reason", "u"}`` (``u`` the
    integral's final wrench, None when off)."""
    out = {}
    for m in methods:
        task = make(skill, trial_seed(int(seed), 0), plant=plant)
        cfg = ExecutionConfig(**{**CONFIGS.get("ours", {}), **COMPENSATION_CANDIDATES.get(m, {})})
        _, trace = run_skill_method("ours", task, cfg)
        task.run()
        ok, reason, _ = task.check()
        out[m] = {"trace": trace, "success": bool(ok), "reason": reason,
                  "u": trace.meta.get("wrench_integral_u")}
    return out


def plot_example(runs: Mapping[str, dict]):
    """Per method: the horizontal distance of the TCP from the commanded reference y* and the
    vertical one [mm] against time, with the trial's outcome in the legend."""
    fig, axes = plt.subplots(1, 2, figsize=(10, 3.2), sharex=True)
    for i, (m, r) in enumerate(runs.items()):
        s = r["trace"].samples
        t = np.asarray(s["time"])
        e = 1e3 * (np.asarray(s["pose"])[:, :3] - np.asarray(s["ref_pose"])[:, :3])
        lab = f"{CANDIDATE_LABELS.get(m, m)}: {'success' if r['success'] else r['reason']}"
        axes[0].plot(t, np.linalg.norm(e[:, :2], axis=1), color=f"C{i}", lw=1, label=lab)
        axes[1].plot(t, e[:, 2], color=f"C{i}", lw=1, label=lab)
    axes[0].set_ylabel("|x - y*| horizontal [mm]")
    axes[1].set_ylabel("z - y*_z [mm]")
    for ax in axes:
        ax.set_xlabel("time [s]")
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=8, frameon=False)
    fig.tight_layout()
    return fig


# ------------------------------------------------------------------------------------------
# The page's numbers
# ------------------------------------------------------------------------------------------
def _rate_text(summary, skill, method, level=None) -> str:
    r = summary[(summary["skill"] == skill) & (summary["method"] == method)]
    if level is not None:
        r = r[r["level"] == level]
    if r.empty or pd.isna(r.iloc[0]["successes"]):
        return "N/A"
    r = r.iloc[0]
    return f"{int(r['successes'])}/{int(r['trials'])}"


def robot_model_values(res: PlantResults, summary: pd.DataFrame,
                       cand_summary: pd.DataFrame) -> dict:
    """The values and sentences the page glues in (computed from the sweeps)."""
    skills = [s for s in R.SKILLS if s in set(summary["skill"])]
    lines = []
    for lv in [lv for lv in LEVELS if lv in set(summary["level"])]:
        cells = ", ".join(f"{R.SKILL_LABELS.get(s, s)} {_rate_text(summary, s, 'ours', lv)}"
                          for s in skills)
        lines.append(f"- `{lv}`: {cells}")
    none = ", ".join(f"{R.SKILL_LABELS.get(s, s)} {_rate_text(cand_summary, s, 'ours-nowrench')}"
                     for s in skills)
    ours = ", ".join(f"{R.SKILL_LABELS.get(s, s)} {_rate_text(cand_summary, s, 'ours')}"
                     for s in skills)
    def total(df, m, level=None):
        c = df[df["method"] == m]
        if level is not None:
            c = c[c["level"] == level]
        c = c[c["successes"].notna()]
        return int(c["successes"].sum()), int(c["trials"].sum())
    k_i, n_i = total(summary, "ours", "identified") if "identified" in set(summary["level"]) \
        else (0, 0)
    k_n, n_n = total(cand_summary, "ours-nowrench")
    return {"ours_by_level": Md("\n".join(lines)), "nowrench_text": Md(none),
            "ours_identified_text": Md(ours), "ours_identified_k": k_i,
            "ours_identified_n": n_i, "nowrench_k": k_n, "nowrench_n": n_n,
            "n_trials": int(res.meta[PLANT_SWEEPS["ideal"]].get("trials", 0))}


def provenance_table(res: PlantResults) -> pd.DataFrame:
    """One provenance line per sweep the page reads (commit, source hash, staleness, trials per
    cell; :func:`lfd.paper.robustness_page.provenance_note`) and the command that wrote it."""
    return pd.DataFrame([{"sweep": f"{name}.csv|json", "provenance": R.provenance_note(meta),
                          "command": meta.get("command", "?")} for name, meta in res.meta.items()]
                        ).set_index("sweep")
