"""Success rates of the four methods on the four forceful skills (paper Table II, Sec. VI-C).

The paper's Table II counts successes out of 10 executions for the pose-based baseline (Rozo et
al. 2020), the demo-replay, the paper's method and the manual programs (Johannsmeier et al.
2019) on Press-PCB, Mount-Gear, Insert-Shaft and Slide-Peg; manual programs exist for the last
two only ("N/A" elsewhere). :data:`PAPER_TABLE2` holds the paper's numbers, typed from its
LaTeX source. This module produces the same table from our simulated trials and compares it
with the paper's, in two ways:

Table II (:func:`run_table2`)
    10 seeded trials per cell, run at build time with :func:`lfd.eval.trials.run_trials` (trial
    ``i`` of base seed ``S`` is scene ``trial_seed(S, i)``, identical for every method), by
    default on :data:`TABLE2_SEED`, a base seed that was not used while the skills, the scenes or
    the baselines were tuned (those used 0, 1, 3, 7, 1000 and 2000).
100 trials per cell (:func:`load_table2_100`)
    A sweep precomputed with :func:`lfd.eval.sweeps.run_sweep` into
    ``data/results/table2_100.csv|json`` (seeds, versions, wall time and the command that
    reruns it are recorded there; :func:`sweep_command` gives that command), read back here.
    Too heavy for a book build (about 1400 trials).

Both give a :class:`SuccessResults` (per-trial rows in the format of the sweep CSV, their
:func:`lfd.eval.sweeps.summarize` with 95 % Wilson intervals, and metadata), from which
:func:`success_table` (ours beside the paper's), :func:`failure_table` (the physical check's
failure reasons per cell, :mod:`lfd.sim.tasks.params`), :func:`metric_table` (the force-relevant
measurement of each skill's check, e.g. the peak press force of Press-PCB),
:func:`compare_with_paper` (per cell: our rate and interval, the paper's, and Fisher's exact
test of the two counts) and :func:`plot_rates` (rates with interval bars, the paper's values as
markers) are built. Success and failure come from the physics of the scene only
(``task.check()``), never from a comparison with a demonstration.
"""

from __future__ import annotations

import json
import math
import os
import time
from collections import Counter
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np
import pandas as pd
from scipy.stats import fisher_exact

from lfd.eval import sweeps
from lfd.eval.baselines import DEFAULT_K, record_trace
from lfd.eval.sweeps import perception_fields, wilson_interval
from lfd.eval.trials import run_trials
from lfd.paper.glue import Md
from lfd.paper.provenance import recorded
from lfd.paper.tables import load_sweep, summarize
from lfd.provenance import versions
from lfd.sim.tasks import params as P

__all__ = [
    "TABLE2_SKILLS",
    "TABLE2_METHODS",
    "SKILL_LABELS",
    "METHOD_LABELS",
    "PAPER_TABLE2",
    "PAPER_TRIALS",
    "TABLE2_SEED",
    "SWEEP_NAME",
    "SWEEP_TRIALS",
    "SWEEP_SEED",
    "SWEEP_SEED_DRAWN",
    "SWEEP_ENV",
    "KEY_METRICS",
    "SuccessResults",
    "records_frame",
    "run_table2",
    "sweep_command",
    "resolve_sweep",
    "load_table2_100",
    "check_cells",
    "success_table",
    "failure_table",
    "metric_table",
    "compare_with_paper",
    "comparison_display",
    "wilson_half_width",
    "many_trials_values",
    "median_metric",
    "table2_values",
    "peg_mechanism_text",
    "peg_mechanism",
    "plot_rates",
    "sweep_info",
    "peak_contact",
]

#: The skills of Table II, in the paper's column order.
TABLE2_SKILLS: tuple[str, ...] = ("press_pcb", "mount_gear", "insert_shaft", "slide_peg")
#: The methods of Table II (names of :data:`lfd.eval.trials.METHODS`), in the paper's row order.
TABLE2_METHODS: tuple[str, ...] = ("pose", "replay", "ours", "manual")
#: The paper's names of the skills (Table II's header).
SKILL_LABELS: dict[str, str] = {"press_pcb": "Press-PCB", "mount_gear": "Mount-Gear",
                                "insert_shaft": "Insert-Shaft", "slide_peg": "Slide-Peg"}
#: The paper's names of the methods (Table II's rows).
METHOD_LABELS: dict[str, str] = {"pose": "Pose-based", "replay": "Demo-replay", "ours": "Ours",
                                 "manual": "Manual"}
#: Executions per cell in the paper's Table II ("out of 10 repeated executions").
PAPER_TRIALS = 10
#: The paper's Table II (successes out of :data:`PAPER_TRIALS`), typed from its LaTeX source
#: (table ``table:results``); ``None`` = "N/A" (no manual program for the first two skills).
PAPER_TABLE2: dict[str, dict[str, int | None]] = {
    "pose": {"press_pcb": 0, "mount_gear": 3, "insert_shaft": 0, "slide_peg": 1},
    "replay": {"press_pcb": 0, "mount_gear": 4, "insert_shaft": 0, "slide_peg": 2},
    "ours": {"press_pcb": 9, "mount_gear": 10, "insert_shaft": 8, "slide_peg": 9},
    "manual": {"press_pcb": None, "mount_gear": None, "insert_shaft": 9, "slide_peg": 9},
}
#: Base seed of the book's Table II run: not used in any tuning (which used 0, 1, 3, 7, 1000,
#: 2000).
TABLE2_SEED = 2021
#: Name, trials per cell and base seed of the precomputed sweep (``data/results/<name>.*``);
#: its base seed differs from :data:`TABLE2_SEED`, so its scenes are new ones.
SWEEP_NAME = "table2_100"
SWEEP_TRIALS = 100
SWEEP_SEED = 3000
#: The date :data:`SWEEP_SEED` was drawn (``YYYY-MM-DD``), or None: 3000 is a tuning seed
#: (:data:`lfd.provenance.TUNING_SEEDS`), so the sweep's command says ``--tuning`` until a base
#: seed drawn afresh replaces it.
SWEEP_SEED_DRAWN: str | None = None
#: Environment variable that points :func:`resolve_sweep` to another sweep (a file stem such as
#: ``/tmp/pilot/table2_100``, one of its two files, or a directory holding ``table2_100.*``).
SWEEP_ENV = "LFD_TABLE2_100"

#: Per skill: (metric of ``task.check()``, label with unit) of the force-relevant measurement,
#: shown by :func:`metric_table` (what the paper's failure reasons are about: the pins touched
#: without pressing, no click, the seat latch, the washer).
KEY_METRICS: dict[str, tuple[str, str]] = {
    "press_pcb": ("peak_force", "peak press force [N]"),
    "mount_gear": ("latch_travel_mm", "seat latch travel [mm]"),
    "insert_shaft": ("plunger_travel_mm", "click plunger travel [mm]"),
    "slide_peg": ("washer_travel_mm", "washer travel [mm]"),
}

#: Columns of the per-trial rows (the sweep CSV's, :data:`lfd.eval.sweeps.TRIAL_COLUMNS`).
_TRIAL_COLUMNS = sweeps.TRIAL_COLUMNS


def _repo_root() -> Path:
    return Path(__file__).resolve().parents[2]


@dataclass
class SuccessResults:
    """Trials of a success-rate experiment.

    ``trials``: one row per trial (columns of the sweep CSV: ``skill, method, trial, seed,
    success, reason, metrics`` (dict), ``applicable, error, wall_s``). ``summary``:
    :func:`lfd.eval.sweeps.summarize` of it (successes/trials per cell, Wilson 95 % interval,
    failures). ``meta``: base ``seed``, ``trials`` per cell, ``skills``, ``methods``,
    ``wall_s`` of the whole run, ``versions``, ``backend`` (and for a sweep its ``command``,
    ``created``, ``name``; ``source`` = where it was read from, or ``"run"``).
    """

    trials: object
    summary: object
    meta: dict = field(default_factory=dict)


def records_frame(records: Sequence[Mapping]):
    """Per-trial DataFrame (the sweep CSV's columns) from records of
    :func:`lfd.eval.trials.run_trial` (as returned by :func:`lfd.eval.trials.run_trials`).

    The trial index within a (skill, method) cell is the order of appearance, which is the
    trial order of :func:`~lfd.eval.trials.run_trials`.
    """
    count: Counter = Counter()
    rows = []
    for r in records:
        missing = [k for k in ("skill", "method", "seed", "success", "reason") if k not in r]
        if missing:
            raise ValueError(f"record lacks {', '.join(missing)}: {dict(r)!r:.200}")
        key = (r["skill"], r["method"])
        rows.append({"skill": r["skill"], "method": r["method"], "trial": count[key],
                     "seed": int(r["seed"]), **perception_fields(r),
                     "success": bool(r["success"]),
                     "reason": str(r["reason"]), "metrics": dict(r.get("metrics", {})),
                     "applicable": bool(r.get("applicable", True)), "error": "",
                     "wall_s": float(r.get("build_s", 0.0)) + float(r.get("run_s", 0.0))})
        count[key] += 1
    return pd.DataFrame(rows, columns=_TRIAL_COLUMNS)


def _versions() -> dict:
    return versions()


def run_table2(trials: int = PAPER_TRIALS, seed: int = TABLE2_SEED,
               skills: Sequence[str] = TABLE2_SKILLS, methods: Sequence[str] = TABLE2_METHODS,
               n_jobs: int = 2, progress: bool = False, scheduler=None) -> SuccessResults:
    """Run Table II: ``trials`` seeded trials of every skill x method (paper: 10).

    Calls :func:`lfd.eval.trials.run_trials` (one job per skill and trial, all methods on the same
    scene; ``n_jobs`` local processes, default 2, or a Dask ``scheduler``) and summarises the
    trials with Wilson intervals. A method that does not apply to a skill (``manual`` on
    press_pcb and mount_gear) gives "N/A" cells.
    """
    if int(trials) < 1:
        raise ValueError(f"trials must be >= 1, got {trials}")
    t0 = time.perf_counter()
    _, records = run_trials(list(skills), list(methods), int(trials), int(seed),
                            n_jobs=n_jobs, progress=progress, scheduler=scheduler)
    wall = time.perf_counter() - t0
    df = records_frame(records)
    meta = {"seed": int(seed), "trials": int(trials), "skills": list(skills),
            "methods": list(methods), "wall_s": round(wall, 3), "versions": _versions(),
            "backend": (f"dask:{scheduler}" if scheduler is not None
                        else f"joblib:n_jobs={n_jobs}" if n_jobs != 1 else "in-process"),
            "source": "run"}
    return SuccessResults(df, summarize(df), meta)


# --- the precomputed sweep -------------------------------------------------------------------
def sweep_command(name: str = SWEEP_NAME, trials: int = SWEEP_TRIALS, seed: int = SWEEP_SEED,
                  skills: Sequence[str] = TABLE2_SKILLS, methods: Sequence[str] = TABLE2_METHODS,
                  results_dir: str | Path | None = None,
                  seed_drawn: str | None = SWEEP_SEED_DRAWN) -> str:
    """The command (run from the repository root) that writes the sweep
    ``<results_dir>/<name>.csv|json`` with :func:`lfd.eval.sweeps.run_sweep` (default: the
    100-trial sweep ``data/results/table2_100``; ``--tuning`` without ``seed_drawn``)."""
    return sweeps.sweep_command(name, skills, methods, trials, seed, results_dir, seed_drawn)


def resolve_sweep(path: str | os.PathLike | None = None) -> tuple[Path, str]:
    """``(directory, name)`` of a sweep: ``path`` if given, else ``$LFD_TABLE2_100``
    (:data:`SWEEP_ENV`), else ``data/results/table2_100`` of the working directory if its JSON
    is there, else that of the repository holding ``lfd`` (so a page run from ``book/`` finds
    it). ``path`` may be a file stem, either of the two files, or a directory (then the name
    is :data:`SWEEP_NAME`)."""
    if path is None:
        path = os.environ.get(SWEEP_ENV) or None
    if path is None:
        cwd = Path("data/results")
        d = cwd if (cwd / f"{SWEEP_NAME}.json").exists() else _repo_root() / "data" / "results"
        return d, SWEEP_NAME
    p = Path(path)
    if p.is_dir():
        return p, SWEEP_NAME
    if p.suffix in (".csv", ".json"):
        p = p.with_suffix("")
    return p.parent, p.name


def load_table2_100(path: str | os.PathLike | None = None,
                    skills: Sequence[str] = TABLE2_SKILLS,
                    methods: Sequence[str] = TABLE2_METHODS) -> SuccessResults:
    """Read the precomputed sweep (:func:`resolve_sweep` finds it) as :class:`SuccessResults`.

    Raises :class:`FileNotFoundError` naming the missing file and the command that writes it,
    and :class:`ValueError` if the sweep lacks a (skill, method) cell or a trial raised
    (:func:`check_cells`).
    """
    d, name = resolve_sweep(path)
    for ext in ("csv", "json"):
        f = d / f"{name}.{ext}"
        if not f.exists():
            raise FileNotFoundError(
                f"no sweep file {f}: the {SWEEP_TRIALS}-trial sweep is precomputed, not run by "
                f"the book. Write it from the repository root with\n    {sweep_command()}\n"
                f"(about {SWEEP_TRIALS * 14} trials; add --jobs/--scheduler to spread them), "
                f"or point ${SWEEP_ENV} to an existing sweep (a file stem such as "
                f"/tmp/pilot/{SWEEP_NAME}).")
    df, meta = load_sweep(name, d)
    check_cells(df, skills, methods)
    summary = summarize(df)
    return SuccessResults(df, summary, {**meta, "source": str((d / name).resolve())})


def check_cells(trials, skills: Sequence[str] = TABLE2_SKILLS,
                methods: Sequence[str] = TABLE2_METHODS) -> None:
    """Raise :class:`ValueError` if ``trials`` (per-trial rows) lacks a (skill, method) cell,
    or if trials raised (reason ``error``), naming them."""
    have = set(zip(trials["skill"], trials["method"]))
    missing = [f"{s}/{m}" for s in skills for m in methods if (s, m) not in have]
    if missing:
        raise ValueError(f"the sweep has no trials of {', '.join(missing)}")
    if "error" in trials:
        err = trials[trials["error"].fillna("").astype(str).str.len() > 0]
        if len(err):
            first = err.iloc[0]
            raise ValueError(f"{len(err)} trial(s) of the sweep raised, e.g. {first['skill']}/"
                             f"{first['method']} seed {first['seed']}: {first['error']}")


# --- tables -----------------------------------------------------------------------------------
def _cell(summary, skill: str, method: str):
    rows = summary[(summary["skill"] == skill) & (summary["method"] == method)]
    if len(rows) != 1:
        raise ValueError(f"no result for {skill}/{method} in the summary")
    return rows.iloc[0]


def _na(row) -> bool:
    """True for a cell where the method does not apply (successes <NA>)."""
    return bool(pd.isna(row["successes"]))


def success_table(summary, paper: bool = True) -> object:
    """Table II: methods (the paper's names and order) x skills, ``k/n`` per cell ("N/A" where
    the method does not apply); with ``paper``, each skill has two columns, ``lfd`` and the
    paper's ``paper``."""
    data = {}
    for s in TABLE2_SKILLS:
        ours, theirs = [], []
        for m in TABLE2_METHODS:
            r = _cell(summary, s, m)
            ours.append("N/A" if _na(r) else f"{int(r['successes'])}/{int(r['trials'])}")
            p = PAPER_TABLE2[m][s]
            theirs.append("N/A" if p is None else f"{p}/{PAPER_TRIALS}")
        if paper:
            data[(SKILL_LABELS[s], "lfd")] = ours
            data[(SKILL_LABELS[s], "paper")] = theirs
        else:
            data[SKILL_LABELS[s]] = ours
    out = pd.DataFrame(data, index=[METHOD_LABELS[m] for m in TABLE2_METHODS])
    out.index.name = "method"
    if paper:
        out.columns = pd.MultiIndex.from_tuples(out.columns, names=["skill", "source"])
    return out


def failure_table(summary) -> object:
    """Failure reasons of the physical check per cell (``reason count, ...``; ``-`` if every
    trial succeeded; ``N/A`` where the method does not apply)."""
    data = {}
    for s in TABLE2_SKILLS:
        col = []
        for m in TABLE2_METHODS:
            r = _cell(summary, s, m)
            if _na(r):
                col.append("N/A")
                continue
            f = str(r["failures"])
            col.append(", ".join(p.replace(":", " ") for p in f.split(";")) if f else "-")
        data[SKILL_LABELS[s]] = col
    out = pd.DataFrame(data, index=[METHOD_LABELS[m] for m in TABLE2_METHODS])
    out.index.name = "method"
    return out


def metric_table(trials) -> object:
    """Per cell, the median and range of the skill's :data:`KEY_METRICS`
    measurement over the trials, as ``"median [min, max]"``: e.g. the peak press force of
    Press-PCB, the travel of the click plunger of Insert-Shaft."""
    data = {}
    for s in TABLE2_SKILLS:
        key, label = KEY_METRICS[s]
        col = []
        for m in TABLE2_METHODS:
            g = trials[(trials["skill"] == s) & (trials["method"] == m)]
            g = g[g["applicable"].astype(bool)]
            vals = [_metric(x, key) for x in g["metrics"]]
            vals = np.array([v for v in vals if v is not None], dtype=float)
            if len(g) == 0:
                col.append("N/A")
            elif len(vals) == 0:
                col.append("-")
            else:
                med, lo, hi = (round(float(v), 1) + 0.0 for v in  # + 0.0: no "-0.0"
                               (np.median(vals), vals.min(), vals.max()))
                col.append(f"{med:.1f} [{lo:.1f}, {hi:.1f}]")
        data[f"{SKILL_LABELS[s]}: {label}"] = col
    out = pd.DataFrame(data, index=[METHOD_LABELS[m] for m in TABLE2_METHODS])
    out.index.name = "method"
    return out


def _metric(metrics, key: str):
    if isinstance(metrics, str):
        metrics = json.loads(metrics) if metrics else {}
    v = metrics.get(key)
    return None if v is None else float(v)


def compare_with_paper(summary, alpha: float = 0.05) -> object:
    """Per (skill, method) cell: our successes/trials, rate and Wilson 95 % interval, the
    paper's count out of 10 with its own Wilson interval, whether the paper's rate lies in our
    interval, and Fisher's exact test (two-sided) of the two counts: ``p_fisher`` and
    ``verdict`` ("consistent" if ``p_fisher >= alpha``, else "lfd higher" or "lfd lower").
    "N/A" cells (no manual program) are left out."""
    rows = []
    for s in TABLE2_SKILLS:
        for m in TABLE2_METHODS:
            r = _cell(summary, s, m)
            p = PAPER_TABLE2[m][s]
            if _na(r) or p is None:
                continue
            k, n = int(r["successes"]), int(r["trials"])
            plo, phi = wilson_interval(p, PAPER_TRIALS)
            pv = float(fisher_exact([[k, n - k], [p, PAPER_TRIALS - p]])[1])
            rate, prate = k / n, p / PAPER_TRIALS
            verdict = ("consistent" if pv >= alpha else
                       "lfd higher" if rate > prate else "lfd lower")
            rows.append({"skill": s, "method": m, "successes": k, "trials": n, "rate": rate,
                         "ci_low": float(r["ci_low"]), "ci_high": float(r["ci_high"]),
                         "paper": p, "paper_rate": prate, "paper_ci_low": plo,
                         "paper_ci_high": phi,
                         "paper_in_ci": bool(r["ci_low"] - 1e-12 <= prate
                                             <= r["ci_high"] + 1e-12),
                         "p_fisher": pv, "verdict": verdict})
    return pd.DataFrame(rows)


def comparison_display(compare) -> object:
    """:func:`compare_with_paper` as the *Many trials* page shows it: labelled cells, counts as
    ``k/n``, intervals as ``[lo, hi]``, indexed by (skill, method)."""
    c = compare
    show = c.assign(
        skill=c["skill"].map(SKILL_LABELS), method=c["method"].map(METHOD_LABELS),
        lfd=[f"{k}/{t}" for k, t in zip(c["successes"], c["trials"], strict=True)],
        **{"lfd 95 % CI": [f"[{a:.2f}, {b:.2f}]"
                           for a, b in zip(c["ci_low"], c["ci_high"], strict=True)],
           "paper": [f"{k}/{PAPER_TRIALS}" for k in c["paper"]],
           "paper 95 % CI": [f"[{a:.2f}, {b:.2f}]"
                             for a, b in zip(c["paper_ci_low"], c["paper_ci_high"], strict=True)]})
    return show[["skill", "method", "lfd", "rate", "lfd 95 % CI", "paper", "paper 95 % CI",
                 "paper_in_ci", "p_fisher", "verdict"]].round(3).set_index(["skill", "method"])


def wilson_half_width(k: int, n: int) -> float:
    """Half width of the Wilson 95 % interval of ``k`` successes in ``n``, in percentage
    points."""
    lo, hi = wilson_interval(k, n)
    return 50 * (hi - lo)


def many_trials_values(res: SuccessResults, compare) -> dict:
    """Every value the *Many trials* page glues into its text, from the sweep ``res`` and its
    :func:`compare_with_paper` (``compare``): ours' totals and weakest cell, the force-blind
    baselines on the forceful skills, the manual programs, the interval widths at the sweep's
    and the paper's number of trials, the verdicts against the paper, ours against manual
    (Fisher's exact test) and the cost. Numbers are plain values, phrases
    :class:`lfd.paper.glue.Md`."""
    n = res.meta["trials"]
    cells = res.summary.set_index(["skill", "method"])
    ours = cells.xs("ours", level="method").loc[list(TABLE2_SKILLS)]
    worst = ours["rate"].idxmin()
    base = cells[cells.index.get_level_values("method").isin(["pose", "replay"])]
    forceful = base[base.index.get_level_values("skill") != "slide_peg"]
    man = cells.xs("manual", level="method").loc[["insert_shaft", "slide_peg"]]
    v = {"n": n, "seed": res.meta["seed"],
         "ours_min_rate": 100 * ours["rate"].min(), "ours_min_skill": Md(SKILL_LABELS[worst]),
         "ours_min_lo": 100 * ours.loc[worst, "ci_low"],
         "ours_min_hi": 100 * ours.loc[worst, "ci_high"],
         "ours_lo_min": 100 * ours["ci_low"].min(),
         "ours_total": int(ours["successes"].sum()), "ours_n": int(ours["trials"].sum()),
         "base_forceful_hi": 100 * forceful["ci_high"].max(),
         "base_forceful_k": int(forceful["successes"].sum()),
         "base_forceful_n": int(forceful["trials"].sum()),
         "replay_peg": 100 * cells.loc[("slide_peg", "replay"), "rate"],
         "replay_peg_lo": 100 * cells.loc[("slide_peg", "replay"), "ci_low"],
         "replay_peg_hi": 100 * cells.loc[("slide_peg", "replay"), "ci_high"],
         "man_ins": 100 * man.loc["insert_shaft", "rate"],
         "man_peg": 100 * man.loc["slide_peg", "rate"],
         "half10": wilson_half_width(9, 10), "halfn": wilson_half_width(round(0.9 * n), n)}
    for k in (9, 6):
        lo, hi = wilson_interval(k, 10)
        v[f"ci{k}_lo"], v[f"ci{k}_hi"] = 100 * lo, 100 * hi
    v["n_cells"] = len(compare)
    for key, verdict in (("n_consistent", "consistent"), ("n_higher", "lfd higher"),
                         ("n_lower", "lfd lower")):
        v[key] = int((compare["verdict"] == verdict).sum())
    for verdict, key in (("lfd higher", "higher_cells"), ("lfd lower", "lower_cells")):
        d = compare[compare["verdict"] == verdict]
        v[key] = Md("; ".join(
            f"{METHOD_LABELS[r.method]} on {SKILL_LABELS[r.skill]} "
            f"({r.successes}/{r.trials} against {r.paper}/{PAPER_TRIALS}, p = {r.p_fisher:.2g})"
            for r in d.itertuples()) if len(d) else "none")
    ours_vs = []
    for s in ("insert_shaft", "slide_peg"):
        a, b = cells.loc[(s, "ours")], cells.loc[(s, "manual")]
        p = fisher_exact([[int(a["successes"]), int(a["trials"] - a["successes"])],
                          [int(b["successes"]), int(b["trials"] - b["successes"])]])[1]
        ours_vs.append(f"{SKILL_LABELS[s]}: ours {int(a['successes'])}/{int(a['trials'])}, "
                       f"manual {int(b['successes'])}/{int(b['trials'])} (p = {p:.2g})")
    v["ours_vs_manual"] = Md("; ".join(ours_vs))
    v["trial_s"] = float(np.nanmedian(res.trials["wall_s"]))
    v["sweep_h"] = res.meta["wall_s"] / 3600
    return v


def median_metric(trials, skill: str, method: str, key: str) -> float:
    """Median of one metric of the check over the trials of a cell."""
    g = trials[(trials["skill"] == skill) & (trials["method"] == method)]
    return float(np.median([m[key] for m in g["metrics"]]))


def table2_values(res: SuccessResults, compare) -> dict:
    """Every value the *Table II* page glues into its text (except :func:`peg_mechanism`), from
    the run ``res`` and its :func:`compare_with_paper` (``compare``): the counts per cell
    (``k_<method>_<skill>``), the totals of ours and of the force-blind baselines beside the
    paper's, the agreement with the paper, the Wilson intervals of 9/10 and 0/10, the
    cells that differ, the median force-dependent metrics per method (``f_pcb_``, ``latch_``,
    ``plunger_``, ``washer_<method>``), the scenes' thresholds (:mod:`lfd.sim.tasks.params`),
    and what the baselines' failures on Mount-Gear are. Numbers are plain values, phrases
    :class:`lfd.paper.glue.Md`."""
    cells = res.summary.set_index(["skill", "method"])
    n = res.meta["trials"]
    v = {}
    for s in TABLE2_SKILLS:
        for m in TABLE2_METHODS:
            k = cells.loc[(s, m), "successes"]
            if not pd.isna(k):
                v[f"k_{m}_{s}"] = int(k)
    ours = [int(cells.loc[(s, "ours"), "successes"]) for s in TABLE2_SKILLS]
    base = [(s, m) for s in TABLE2_SKILLS for m in ("pose", "replay")]
    forceful = [c for c in base if c[0] != "slide_peg"]
    v.update({"seed": res.meta["seed"], "n_per_cell": n, "n_ours": 4 * n, "n_base": 8 * n,
              "n_base_forceful": 6 * n, "ours_min": min(ours), "ours_total": sum(ours),
              "paper_ours_total": sum(PAPER_TABLE2["ours"].values()),
              "base_total": sum(int(cells.loc[c, "successes"]) for c in base),
              "paper_base_total": sum(PAPER_TABLE2[m][s] for s, m in base),
              "base_forceful_total": sum(int(cells.loc[c, "successes"]) for c in forceful),
              "paper_base_forceful_total": sum(PAPER_TABLE2[m][s] for s, m in forceful),
              "n_cells": len(compare),
              "n_consistent": int((compare["verdict"] == "consistent").sum()),
              "n_in_ci": int(compare["paper_in_ci"].sum()),
              "ci9_lo": wilson_interval(9, 10)[0], "ci9_hi": wilson_interval(9, 10)[1],
              "ci0_hi": wilson_interval(0, 10)[1]})
    diff = compare[compare["verdict"] != "consistent"]
    v["diff_cells"] = Md("; ".join(
        f"{METHOD_LABELS[r.method]} on {SKILL_LABELS[r.skill]}: {r.successes}/{r.trials}"
        f" here, {r.paper}/{PAPER_TRIALS} in the paper (p = {r.p_fisher:.3f})"
        for r in diff.itertuples()) if len(diff) else "none")
    t = res.trials
    for m in TABLE2_METHODS:
        if m != "manual":
            v[f"f_pcb_{m}"] = median_metric(t, "press_pcb", m, "peak_force")
            v[f"latch_{m}"] = median_metric(t, "mount_gear", m, "latch_travel_mm")
        v[f"plunger_{m}"] = median_metric(t, "insert_shaft", m, "plunger_travel_mm")
        v[f"washer_{m}"] = median_metric(t, "slide_peg", m, "washer_travel_mm")
    v.update({"pcb_need": 2 * P.PCB_PIN_FORCE, "pcb_damage": P.PCB_DAMAGE_FORCE,
              "pcb_travel": 1e3 * P.PCB_TRAVEL, "click_force": P.SHAFT_CLICK_FORCE,
              "click_done": 1e3 * P.SHAFT_CLICK_DONE, "mount_latch": P.MOUNT_LATCH_FORCE,
              "peg_latch": P.PEG_LATCH_FORCE, "peg_click": 1e3 * P.PEG_LATCH_CLICK,
              "spread": 100 * P.BREAKAWAY_SPREAD, "k_default": float(DEFAULT_K[2])})
    mg = t[(t["skill"] == "mount_gear") & t["method"].isin(["pose", "replay"])]
    mg_fail = mg[~mg["success"].astype(bool)]
    mg_reasons = mg_fail["reason"].value_counts()
    v["mount_note"] = Md(
        "every failure of the two is `not_seated`: the gear reaches the end of the tunnel but "
        "the pose-only reference at the default stiffness does not push the seat latch"
        if len(mg_fail) and set(mg_reasons.index) == {"not_seated"} else
        "their failures are " + ", ".join(f"`{r}` {c}" for r, c in mg_reasons.items())
        if len(mg_fail) else "they do not fail here")
    v["run_s"] = res.meta["wall_s"]
    v["n_trials"] = int(t["applicable"].sum())
    return v


def peg_mechanism_text(seed: int | None, contact: Mapping | None) -> Md:
    """How the replay pushed the washer of Slide-Peg, from :func:`peak_contact` of its first
    successful trial (scene ``seed``): beyond its set-point (the arm's momentum pushes) or
    short of it (the spring pushes)."""
    if seed is None:
        return Md("no replay of Slide-Peg succeeded in this run")
    pc = contact
    return Md(
        f"in the first successful replay (scene seed {seed}) the contact force peaks at "
        f"{pc['force']:.0f} N, {pc['t']:.2f} s into the replay, while the TCP moves at "
        f"{abs(pc['v']) * 1e3:.0f} mm/s and is {pc['beyond_mm']:.1f} mm "
        + ("*beyond* its set-point: the spring pulls back, the push comes from the arm's "
           "momentum" if pc["beyond_mm"] > 0 else
           "short of its set-point: here the spring does push"))


def peg_mechanism(trials) -> dict:
    """``{"peg_mech": ...}``: :func:`peg_mechanism_text` of the first successful replay of
    Slide-Peg in ``trials``, re-executed with :func:`lfd.eval.baselines.record_trace`."""
    ok = trials[(trials["skill"] == "slide_peg") & (trials["method"] == "replay")
                & trials["success"].astype(bool)]
    if not len(ok):
        return {"peg_mech": peg_mechanism_text(None, None)}
    seed0 = int(ok["seed"].iloc[0])
    return {"peg_mech": peg_mechanism_text(
        seed0, peak_contact(record_trace("slide_peg", "replay", seed0)))}


# --- figure -----------------------------------------------------------------------------------
#: Colours of the methods in :func:`plot_rates`.
METHOD_COLORS = {"pose": "tab:orange", "replay": "tab:purple", "ours": "tab:blue",
                 "manual": "tab:green"}


def plot_rates(summary, ax=None, paper: bool = True, title: str | None = None):
    """Success rate per skill (groups) and method (colours) with its Wilson 95 % interval as
    bars; the paper's rate (out of 10) as a black cross beside each point; "N/A" cells
    marked. Returns the figure."""
    if ax is None:
        fig, ax = plt.subplots(figsize=(9.0, 4.0), layout="constrained")
    else:
        fig = ax.figure
    width = 0.8 / len(TABLE2_METHODS)
    for j, m in enumerate(TABLE2_METHODS):
        xs, ys, lo, hi, px, py = [], [], [], [], [], []
        for i, s in enumerate(TABLE2_SKILLS):
            x = i + (j - (len(TABLE2_METHODS) - 1) / 2) * width
            r = _cell(summary, s, m)
            if _na(r):
                ax.text(x, 0.02, "N/A", ha="center", va="bottom", fontsize=7, rotation=90,
                        color=METHOD_COLORS[m])
                continue
            xs.append(x)
            ys.append(float(r["rate"]))
            lo.append(float(r["rate"]) - float(r["ci_low"]))
            hi.append(float(r["ci_high"]) - float(r["rate"]))
            if PAPER_TABLE2[m][s] is not None:
                px.append(x + 0.3 * width)
                py.append(PAPER_TABLE2[m][s] / PAPER_TRIALS)
        n = _trials_label(summary, m)
        ax.errorbar(xs, ys, yerr=[lo, hi], fmt="o", color=METHOD_COLORS[m], capsize=3,
                    label=f"{METHOD_LABELS[m]} (lfd, {n})")
        if paper and px:
            ax.plot(px, py, "x", color="k", ms=6, mew=1.5,
                    label="paper (out of 10)" if j == 0 else None)
    ax.set_xticks(range(len(TABLE2_SKILLS)), [SKILL_LABELS[s] for s in TABLE2_SKILLS])
    ax.set_ylim(-0.03, 1.05)
    ax.set_ylabel("success rate")
    ax.grid(axis="y", alpha=0.3)
    ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=8, frameon=False)
    ax.set_title(title or "success rate with 95 % Wilson intervals; x: the paper's Table II")
    return fig


def _trials_label(summary, method: str) -> str:
    g = summary[(summary["method"] == method) & ~pd.isna(summary["successes"])]
    n = {int(t) for t in g["trials"]}
    return "n = " + "/".join(str(v) for v in sorted(n)) if n else "n/a"


# --- provenance -------------------------------------------------------------------------------
def sweep_info(meta: Mapping) -> dict:
    """What a page shows of a sweep's record: command, base seed, trials per cell, versions,
    wall time (s and h), backend, creation time, errors and the file it was read from."""
    wall = meta.get("wall_s")
    block = recorded(meta)
    v = block["versions"]
    return {"command": meta.get("command", "(run in this page)"),
            "seed": meta.get("seed"), "trials per cell": meta.get("trials"),
            "skills": ", ".join(meta.get("skills", [])),
            "methods": ", ".join(meta.get("methods", [])),
            "versions": ", ".join(f"{k} {val}" for k, val in v.items()),
            "wall time": (f"{wall:.0f} s ({wall / 3600:.2f} h)"
                          if isinstance(wall, (int, float)) and math.isfinite(wall) else "?"),
            "backend": meta.get("backend", "?"), "created": block.get("created", "?"),
            "errors": meta.get("errors", 0), "source": meta.get("source", "?")}


# --- the mechanism behind a success -------------------------------------------------------------
def peak_contact(trace, axis: int = 2) -> dict:
    """Where the contact force along ``axis`` (default z) of an executed trajectory
    (:class:`lfd.eval.baselines.BaselineTrace`, from :func:`lfd.eval.baselines.record_trace`)
    peaks: its time ``t`` [s], the force ``force`` [N] (magnitude of the wrench component), how
    far the TCP is *beyond* its impedance set-point along the push at that moment, ``beyond_mm``
    (> 0: the arm has overshot the set-point, carried by its momentum, so the force is not the
    spring's ``K (x_d - x)``), the TCP velocity ``v`` [m/s] (finite differences) and the
    direction of the push ``sign`` (-1 = towards -axis). Raises ``ValueError`` on an empty
    trace."""
    t = np.asarray(trace.t, dtype=float)
    if t.size < 2:
        raise ValueError("trace has fewer than 2 samples")
    f = np.asarray(trace.wrench, dtype=float)[:, axis]
    x = np.asarray(trace.pose, dtype=float)[:, axis]
    xd = np.asarray(trace.target, dtype=float)[:, axis]
    j = int(np.argmax(np.abs(f)))
    # the environment pushes back against the motion: the push is along -sign(f)
    sign = -1.0 if f[j] > 0 else 1.0
    v = np.gradient(x, t)
    return {"t": float(t[j]), "force": float(abs(f[j])),
            "beyond_mm": float(1e3 * sign * (x[j] - xd[j])), "v": float(v[j]),
            "sign": sign}
