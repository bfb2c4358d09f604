"""Success rates on the four forceful skills (paper Table II, Sec. VI-C): five rows and a
sensitivity run.

The paper's Table II counts successes out of 10 executions for the pose-based baseline (Rozo et
al. 2020), the demo-replay, the paper's method and the manual programs (Johannsmeier et al.
2019) on Press-PCB, Mount-Gear, Insert-Shaft and Slide-Peg; manual programs exist for the last
two only ("N/A" elsewhere). :data:`PAPER_TABLE2` holds the paper's numbers, typed from its
LaTeX source. Our table has five rows (:data:`TABLE2_METHODS`): the paper's method appears
twice, as the paper writes it (``paper``) and as lfd's variant (``ours``, whose departures from
the text are :data:`lfd.eval.methods.DEVIATIONS`, shown by :func:`deviations_table`); the
paper's single "ours" row is set beside both (:data:`PAPER_ROWS`). The sensitivity run
``pose-stiff`` (:data:`SENSITIVITY_METHODS`) is run on the same scenes and shown apart
(:func:`sensitivity_table`), not as a row of Table II. Every table and text function works on
the rows a result has, so a stored sweep written before a method existed still reads (with the
missing rows named, :func:`missing_note`). This module produces the table from our simulated
trials and compares it with the paper's, in two ways:

Table II (:func:`run_table2`)
    10 seeded trials per cell (:func:`page_trials`: ``$LFD_TABLE2_TRIALS`` to change it), run at
    build time with :func:`lfd.eval.trials.run_trials` (trial ``i`` of base seed ``S`` is scene
    ``trial_seed(S, i)``, identical for every method), by default on :data:`TABLE2_SEED`, drawn
    on :data:`TABLE2_SEED_DRAWN` after the defaults were frozen; the run's record carries the
    provenance stamp of this build (:func:`build_note`).
100 trials per cell (:func:`load_table2_100`)
    A sweep precomputed with :func:`lfd.eval.sweeps.run_sweep` into
    ``data/results/table2_100.csv|json`` (seeds, versions, provenance, wall time and the command
    that reruns it are recorded there; :func:`sweep_command` gives that command), read back
    here. Too heavy for a book build (about 1800 trials).

Both give a :class:`SuccessResults` (per-trial rows in the format of the sweep CSV, their
:func:`lfd.eval.sweeps.summarize` with 95 % Wilson intervals, and metadata), from which
:func:`success_table` (ours beside the paper's), :func:`failure_table` (the physical check's
failure reasons per cell, :mod:`lfd.sim.tasks.params`), :func:`metric_table` (the force-relevant
measurement of each skill's check, e.g. the peak press force of Press-PCB),
:func:`compare_with_paper` (per cell: our rate and interval, the paper's, and Fisher's exact
test of the two counts) and :func:`plot_rates` (rates with interval bars, the paper's values as
markers) are built; the pages' sentences are phrases computed from the same data
(:func:`table2_values`, :func:`many_trials_values`), so they stay true whatever the counts are.
Success and failure come from the physics of the scene only (``task.check()``), never from a
comparison with a demonstration.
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
from lfd.eval.methods import DEVIATIONS, EXECUTION_STIFFNESS, SHARED_DEVIATIONS, Deviation
from lfd.eval.sweeps import perception_fields, wilson_interval
from lfd.eval.trials import run_trials
from lfd.paper import classroom
from lfd.paper.glue import Md
from lfd.paper.provenance import provenance_note, recorded
from lfd.paper.tables import load_sweep, summarize
from lfd.provenance import TUNING_SEEDS, stamp, versions
from lfd.sim.tasks import params as P
from lfd.sim.tasks.params import DEFAULT_PERCEPTION

__all__ = [
    "TABLE2_SKILLS", "TABLE2_METHODS", "SENSITIVITY_METHODS", "SKILL_LABELS", "METHOD_LABELS",
    "METHOD_COLORS", "PAPER_TABLE2", "PAPER_ROWS", "PAPER_TRIALS", "TABLE2_SEED",
    "TABLE2_SEED_DRAWN", "REPORT_SEED", "TRIALS_ENV", "SWEEP_NAME", "SWEEP_TRIALS", "SWEEP_METHODS",
    "SWEEP_SEED", "SWEEP_SEED_DRAWN", "SWEEP_ENV", "ABLATIONS_NAME", "KEY_METRICS",
    "FORCE_BLIND", "FORCE_AWARE", "SuccessResults", "records_frame", "page_trials", "run_table2",
    "build_note", "sweep_command", "resolve_sweep", "load_table2_100", "check_cells",
    "raised_trials", "missing_note", "present_methods", "paper_count", "success_table",
    "failure_table",
    "sensitivity_table", "metric_table", "perception_values", "compare_with_paper",
    "comparison_display", "wilson_half_width", "load_ablations", "ablation_counts",
    "ablations_note", "deviations_table", "shared_deviations_table", "failure_summary",
    "ordering_note",
    "paper_vs_ours", "stiffness_note", "many_trials_values", "median_metric", "table2_values",
    "peg_mechanism_text", "peg_mechanism", "plot_rates", "sweep_info", "peak_contact"
]

#: The skills of Table II, in the paper's column order.
TABLE2_SKILLS: tuple[str, ...] = ("press_pcb", "mount_gear", "insert_shaft", "slide_peg")
#: The methods of Table II (names of :data:`lfd.eval.trials.METHODS`), in the paper's row order
#: with the paper's method as written (``paper``) before lfd's variant of it (``ours``).
TABLE2_METHODS: tuple[str, ...] = ("pose", "replay", "paper", "ours", "manual")
#: Sensitivity runs shown beside Table II, not as rows of it: ``pose-stiff`` is the pose-based
#: skill at ours' free-space stiffness (does stiffness alone make it succeed?). Run in the same
#: :func:`lfd.eval.trials.run_trials` call as the table, so its scenes are the table's.
SENSITIVITY_METHODS: tuple[str, ...] = ("pose-stiff",)
#: The paper's names of the skills (Table II's header).
SKILL_LABELS: dict[str, str] = {"press_pcb": "Press-PCB", "mount_gear": "Mount-Gear",
                                "insert_shaft": "Insert-Shaft", "slide_peg": "Slide-Peg"}
#: The names of the methods on the pages (the paper's for its rows; ``ours`` is named as lfd's
#: variant, since the paper's method as written is the ``paper`` row).
METHOD_LABELS: dict[str, str] = {"pose": "Pose-based", "replay": "Demo-replay",
                                 "paper": "Paper (as written)", "ours": "Ours (lfd variant)",
                                 "manual": "Manual",
                                 "pose-stiff": "Pose-based at ours' free-space stiffness"}
#: Executions per cell in the paper's Table II ("out of 10 repeated executions").
PAPER_TRIALS = 10
#: The paper's Table II (successes out of :data:`PAPER_TRIALS`), typed from its LaTeX source
#: (table ``table:results``), by the paper's own rows; ``None`` = "N/A" (no manual program for
#: the first two skills).
PAPER_TABLE2: dict[str, dict[str, int | None]] = {
    "pose": {"press_pcb": 0, "mount_gear": 3, "insert_shaft": 0, "slide_peg": 1},
    "replay": {"press_pcb": 0, "mount_gear": 4, "insert_shaft": 0, "slide_peg": 2},
    "ours": {"press_pcb": 9, "mount_gear": 10, "insert_shaft": 8, "slide_peg": 9},
    "manual": {"press_pcb": None, "mount_gear": None, "insert_shaft": 9, "slide_peg": 9},
}
#: Our method -> the paper's row of :data:`PAPER_TABLE2` it is compared with. The paper has no
#: separate row for its method "as written": its "ours" row *is* the paper's method, so both our
#: ``paper`` (the paper's text executed literally) and our ``ours`` (lfd's variant) are set
#: beside it. A method without an entry (``pose-stiff``) has no number in the paper.
PAPER_ROWS: dict[str, str] = {"pose": "pose", "replay": "replay", "paper": "ours",
                              "ours": "ours", "manual": "manual"}
#: Base seed of the book's Table II run, and the date it was drawn (None: a tuning seed): drawn
#: with ``secrets.randbelow`` after lfd's defaults were frozen (the rotation in contact,
#: 2026-12-22; redrawn the same day after mount_gear's teacher change, and again after the
#: identified plant and the wrench-balance integral became the defaults), never looked at before
#: the report. :data:`REPORT_SEED` is the same seed.
TABLE2_SEED = 182182084
TABLE2_SEED_DRAWN: str | None = "2026-12-22"
REPORT_SEED = TABLE2_SEED
#: Environment variable that sets the trials per cell of the Table II page (:func:`page_trials`;
#: default :data:`PAPER_TRIALS`), e.g. 1 to try the page quickly.
TRIALS_ENV = "LFD_TABLE2_TRIALS"
#: Trials per cell of the Table II page in classroom mode (:func:`page_trials`).
CLASSROOM_TRIALS = 1
#: Name, trials per cell, methods and base seed of the precomputed sweep
#: (``data/results/<name>.*``); its base seed differs from :data:`TABLE2_SEED`, so its scenes are
#: new ones. Its methods are Table II's and the sensitivity runs.
SWEEP_NAME = "table2_100"
SWEEP_TRIALS = 100
SWEEP_METHODS: tuple[str, ...] = TABLE2_METHODS + SENSITIVITY_METHODS
#: Drawn by the lead with ``secrets.randbelow`` on :data:`SWEEP_SEED_DRAWN`, after the defaults
#: were frozen (the sweep's command says ``--seed-drawn`` with that date).
SWEEP_SEED = 647085946
SWEEP_SEED_DRAWN: str | None = "2026-12-22"
#: Environment variable that points :func:`resolve_sweep` to another sweep (a file stem such as
#: ``/tmp/pilot/table2_100``, one of its two files, or a directory holding ``table2_100.*``).
SWEEP_ENV = "LFD_TABLE2_100"
#: Name of the stored ablation sweep whose counts :func:`deviations_table` shows.
ABLATIONS_NAME = "ablations"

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
                     "seed": int(r["seed"]), **perception_fields(r), "plant": r.get("plant", ""),
                     "success": bool(r["success"]),
                     "reason": str(r["reason"]), "metrics": dict(r.get("metrics", {})),
                     "applicable": bool(r.get("applicable", True)), "error": "",
                     "wall_s": float(r.get("build_s", 0.0)) + float(r.get("run_s", 0.0))})
        count[key] += 1
    return pd.DataFrame(rows, columns=_TRIAL_COLUMNS)


def _versions() -> dict:
    return versions()


def page_trials(default: int = PAPER_TRIALS) -> int:
    """Trials per cell of the Table II page: ``$LFD_TABLE2_TRIALS`` (:data:`TRIALS_ENV`) if set,
    else ``default`` (the paper's 10), or :data:`CLASSROOM_TRIALS` in classroom mode
    (:mod:`lfd.paper.classroom`). A smaller number builds the page quickly; its text is computed
    from whatever ran."""
    raw = os.environ.get(TRIALS_ENV, "").strip()
    if not raw:
        return int(classroom.trials(default, CLASSROOM_TRIALS))
    try:
        n = int(raw)
    except ValueError:
        raise ValueError(f"${TRIALS_ENV} must be a positive integer, got {raw!r}") from None
    if n < 1:
        raise ValueError(f"${TRIALS_ENV} must be a positive integer, got {raw!r}")
    return n


def run_table2(trials: int = PAPER_TRIALS, seed: int = TABLE2_SEED,
               skills: Sequence[str] = TABLE2_SKILLS,
               methods: Sequence[str] = TABLE2_METHODS + SENSITIVITY_METHODS,
               n_jobs: int = 2, progress: bool = False, scheduler=None,
               perception: str = DEFAULT_PERCEPTION,
               seed_drawn: str | None = None) -> SuccessResults:
    """Run Table II: ``trials`` seeded trials of every skill x method (paper: 10), the
    sensitivity methods included (one :func:`lfd.eval.trials.run_trials` call, so every method
    meets the same scenes).

    ``run_trials`` runs one job per skill and trial, all methods on the same scene (``n_jobs``
    local processes, default 2, or a Dask ``scheduler``), every method given the perceived
    frames of level ``perception``; the trials are summarised with Wilson intervals. A method
    that does not apply to a skill (``manual`` on press_pcb and mount_gear) gives "N/A" cells.
    ``meta["provenance"]`` is :func:`lfd.provenance.stamp` of this run (commit, results hash,
    the base seed and ``seed_drawn``: for :data:`TABLE2_SEED` its date
    :data:`TABLE2_SEED_DRAWN` unless given).
    """
    if int(trials) < 1:
        raise ValueError(f"trials must be >= 1, got {trials}")
    if seed_drawn is None and int(seed) == TABLE2_SEED:
        seed_drawn = TABLE2_SEED_DRAWN
    block = stamp(int(seed), seed_drawn)
    t0 = time.perf_counter()
    _, records = run_trials(list(skills), list(methods), int(trials), int(seed),
                            n_jobs=n_jobs, progress=progress, scheduler=scheduler,
                            perception=perception)
    wall = time.perf_counter() - t0
    df = records_frame(records)
    meta = {"seed": int(seed), "seed_drawn": block["seed_drawn"], "trials": int(trials),
            "skills": list(skills), "methods": list(methods), "perception": perception,
            "wall_s": round(wall, 3), "versions": _versions(),
            "backend": (f"dask:{scheduler}" if scheduler is not None
                        else f"joblib:n_jobs={n_jobs}" if n_jobs != 1 else "in-process"),
            "source": "run", "provenance": block}
    return SuccessResults(df, summarize(df), meta)


def build_note(meta: Mapping) -> Md:
    """One sentence on where a run of this build comes from (:func:`run_table2`'s ``meta``):
    computed now, at which commit, with which results hash, on which base seed drawn when."""
    b = recorded(meta)
    commit = b.get("commit") or ""
    at = f"at commit `{commit[:7]}`" if commit else "outside a git checkout (no commit)"
    if b.get("dirty"):
        at += " with uncommitted changes"
    h = b.get("results_hash")
    seed = b.get("seed", meta.get("seed"))
    drawn = b.get("seed_drawn") or meta.get("seed_drawn")
    origin = (f"base seed {seed}, drawn {drawn} after the defaults were frozen" if drawn else
              f"base seed {seed}, a **tuning** seed (looked at while tuning)"
              if seed is not None and int(seed) in TUNING_SEEDS else
              f"base seed {seed}, no date of drawing recorded")
    return Md(f"Computed now, by this build {at} (results hash "
              f"{f'`{h[:8]}`' if h else 'none'}); {origin}.")


# --- the precomputed sweep -------------------------------------------------------------------
def sweep_command(name: str = SWEEP_NAME, trials: int = SWEEP_TRIALS, seed: int = SWEEP_SEED,
                  skills: Sequence[str] = TABLE2_SKILLS, methods: Sequence[str] = SWEEP_METHODS,
                  results_dir: str | Path | None = None,
                  seed_drawn: str | None = SWEEP_SEED_DRAWN) -> str:
    """The command (run from the repository root) that writes the sweep
    ``<results_dir>/<name>.csv|json`` with :func:`lfd.eval.sweeps.run_sweep` (default: the
    100-trial sweep ``data/results/table2_100`` with :data:`SWEEP_METHODS`, on
    :data:`SWEEP_SEED` drawn :data:`SWEEP_SEED_DRAWN`; ``--tuning`` without ``seed_drawn``)."""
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
                    methods: Sequence[str] = SWEEP_METHODS,
                    allow_missing: bool = False) -> SuccessResults:
    """Read the precomputed sweep (:func:`resolve_sweep` finds it) as :class:`SuccessResults`.

    Raises :class:`FileNotFoundError` naming the missing file and the command that writes it,
    and :class:`ValueError` if a trial raised or (unless ``allow_missing``) the sweep lacks a
    (skill, method) cell (:func:`check_cells`). With ``allow_missing`` a sweep written before
    some methods existed is read as it is; ``meta["missing"]`` lists the cells it lacks (a page
    says so, :func:`missing_note`).
    """
    d, name = resolve_sweep(path)
    for ext in ("csv", "json"):
        f = d / f"{name}.{ext}"
        if not f.exists():
            raise FileNotFoundError(
                f"no sweep file {f}: the {SWEEP_TRIALS}-trial sweep is precomputed, not run by "
                f"the book. Write it from the repository root with\n    {sweep_command()}\n"
                f"(about {SWEEP_TRIALS * 18} trials; add --jobs/--scheduler to spread them), "
                f"or point ${SWEEP_ENV} to an existing sweep (a file stem such as "
                f"/tmp/pilot/{SWEEP_NAME}).")
    df, meta = load_sweep(name, d)
    missing = check_cells(df, skills, methods, allow_missing=allow_missing)
    summary = summarize(df)
    return SuccessResults(df, summary, {**meta, "source": str((d / name).resolve()),
                                        "missing": missing, "raised": raised_trials(df)})


def check_cells(trials, skills: Sequence[str] = TABLE2_SKILLS,
                methods: Sequence[str] = SWEEP_METHODS, allow_missing: bool = False) -> list[str]:
    """The (skill, method) cells ``skill/method`` that ``trials`` (per-trial rows) lacks.

    Raises :class:`ValueError` naming them if there are any and not ``allow_missing``. Trials
    that raised (a non-empty ``error``) are not missing cells: :func:`raised_trials` lists them,
    and the summaries count them apart (``errors``), never as trials."""
    have = set(zip(trials["skill"], trials["method"]))
    missing = [f"{s}/{m}" for s in skills for m in methods if (s, m) not in have]
    if missing and not allow_missing:
        raise ValueError(f"the sweep has no trials of {', '.join(missing)}")
    return missing


def raised_trials(trials) -> list[str]:
    """``skill/method seed S: error`` of every trial of ``trials`` that raised instead of
    reaching the scene's check (the sweep keeps it with reason ``error``)."""
    if "error" not in trials:
        return []
    err = trials[trials["error"].fillna("").astype(str).str.len() > 0]
    return [f"{r['skill']}/{r['method']} seed {r['seed']}: {r['error']}"
            for _, r in err.iterrows()]


def missing_note(meta: Mapping) -> Md:
    """What a page says about the cells a stored sweep lacks (``meta["missing"]`` of
    :func:`load_table2_100`): the methods without trials (and on which skills, if not all),
    and the command that writes the complete sweep; or that it has every cell."""
    missing = list(meta.get("missing") or [])
    raised = list(meta.get("raised") or [])
    note = (f" **{len(raised)} trial(s) raised** instead of reaching the scene's check, and are "
            f"counted in no cell's trials: {'; '.join(f'`{r}`' for r in raised)}."
            if raised else "")
    if not missing:
        return Md("The stored sweep has every row of the table and of the sensitivity run."
                  + note)
    by_method: dict[str, list[str]] = {}
    for cell in missing:
        s, m = cell.split("/", 1)
        by_method.setdefault(m, []).append(s)
    parts = [f"`{m}`" + ("" if len(ss) == len(TABLE2_SKILLS) else
                         f" (on {', '.join(SKILL_LABELS.get(s, s) for s in ss)})")
             for m, ss in by_method.items()]
    return Md(f"**The stored sweep lacks the rows {', '.join(parts)}**: it was written before "
              f"they were methods; the tables below show the rows it has. Rerun "
              f"`{sweep_command()}` to complete it." + note)


# --- tables -----------------------------------------------------------------------------------
def present_methods(summary, methods: Sequence[str] = TABLE2_METHODS) -> list[str]:
    """The methods of ``methods`` that ``summary`` (or per-trial rows) has, in that order."""
    have = set(summary["method"])
    return [m for m in methods if m in have]


def paper_count(method: str, skill: str) -> int | None:
    """The paper's successes out of :data:`PAPER_TRIALS` for our ``method`` on ``skill``
    (through :data:`PAPER_ROWS`), or None: "N/A" in the paper, or a method it has no row for."""
    row = PAPER_ROWS.get(method)
    return None if row is None else PAPER_TABLE2[row][skill]


def _cell(summary, skill: str, method: str):
    rows = summary[(summary["skill"] == skill) & (summary["method"] == method)]
    if len(rows) != 1:
        raise ValueError(f"no result for {skill}/{method} in the summary")
    return rows.iloc[0]


def _na(row) -> bool:
    """True for a cell where the method does not apply (successes <NA>)."""
    return bool(pd.isna(row["successes"]))


def _count(row) -> str:
    return "N/A" if _na(row) else f"{int(row['successes'])}/{int(row['trials'])}"


def _frame(data: dict, methods: Sequence[str]):
    out = pd.DataFrame(data, index=[METHOD_LABELS.get(m, m) for m in methods])
    out.index.name = "method"
    return out


def success_table(summary, paper: bool = True,
                  methods: Sequence[str] = TABLE2_METHODS) -> object:
    """Table II: the ``methods`` that ``summary`` has (in the paper's order) x skills, ``k/n``
    per cell ("N/A" where the method does not apply); with ``paper``, each skill has two
    columns, ``lfd`` and the paper's ``paper`` (:func:`paper_count`: the paper's "ours" row
    beside both our ``paper`` and ``ours``; "-" for a method the paper has no row for)."""
    ms = present_methods(summary, methods)
    data = {}
    for s in TABLE2_SKILLS:
        ours = [_count(_cell(summary, s, m)) for m in ms]
        theirs = []
        for m in ms:
            p = paper_count(m, s)
            theirs.append("-" if m not in PAPER_ROWS else "N/A" if p is None
                          else f"{p}/{PAPER_TRIALS}")
        if paper:
            data[(SKILL_LABELS[s], "lfd")] = ours
            data[(SKILL_LABELS[s], "paper")] = theirs
        else:
            data[SKILL_LABELS[s]] = ours
    out = _frame(data, ms)
    if paper:
        out.columns = pd.MultiIndex.from_tuples(out.columns, names=["skill", "source"])
    return out


def _failures(row) -> str:
    if _na(row):
        return "N/A"
    f = str(row["failures"])
    return ", ".join(p.replace(":", " ") for p in f.split(";")) if f else "-"


def failure_table(summary, methods: Sequence[str] = TABLE2_METHODS) -> object:
    """Failure reasons of the physical check per cell (``reason count, ...``; ``-`` if every
    trial succeeded; ``N/A`` where the method does not apply), for the ``methods`` that
    ``summary`` has."""
    ms = present_methods(summary, methods)
    return _frame({SKILL_LABELS[s]: [_failures(_cell(summary, s, m)) for m in ms]
                   for s in TABLE2_SKILLS}, ms)


def sensitivity_table(summary, methods: Sequence[str] = SENSITIVITY_METHODS,
                      reference: Sequence[str] = ("pose", "ours")) -> object:
    """The sensitivity runs beside the rows they vary (default: ``pose-stiff`` between ``pose``
    and ``ours``, all on the same scenes): per skill the successes ``k/n`` and the failure
    reasons. Only the methods ``summary`` has."""
    order = [m for m in (reference[0], *methods, *reference[1:])]
    ms = present_methods(summary, order)
    data = {}
    for s in TABLE2_SKILLS:
        data[(SKILL_LABELS[s], "successes")] = [_count(_cell(summary, s, m)) for m in ms]
        data[(SKILL_LABELS[s], "failures")] = [_failures(_cell(summary, s, m)) for m in ms]
    out = _frame(data, ms)
    out.columns = pd.MultiIndex.from_tuples(out.columns, names=["skill", ""])
    return out


def metric_table(trials, methods: Sequence[str] = TABLE2_METHODS) -> object:
    """Per cell, the median and range of the skill's :data:`KEY_METRICS`
    measurement over the trials, as ``"median [min, max]"``: e.g. the peak press force of
    Press-PCB, the travel of the click plunger of Insert-Shaft (the ``methods`` that ``trials``
    has)."""
    ms = present_methods(trials, methods)
    data = {}
    for s in TABLE2_SKILLS:
        key, label = KEY_METRICS[s]
        col = []
        for m in ms:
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
    return _frame(data, ms)


def _metric(metrics, key: str):
    if isinstance(metrics, str):
        metrics = json.loads(metrics) if metrics else {}
    v = metrics.get(key)
    return None if v is None else float(v)


def perception_values(trials) -> dict:
    """The perception every method was given in ``trials``: ``perception_level`` (the level, or
    the levels joined; "not recorded" for rows written before the perception model),
    ``perception_pos_mm`` and ``perception_yaw_deg`` (mean over the trials of each trial's mean
    absolute frame error; NaN if not recorded) and ``perception_note`` (a phrase)."""
    levels = ([str(x) for x in pd.unique(trials["perception"]) if str(x) not in ("", "nan")]
              if "perception" in trials else [])
    pos = _mean_col(trials, "perception_pos_mm")
    yaw = _mean_col(trials, "perception_yaw_deg")
    level = ", ".join(f"`{lv}`" for lv in levels) if levels else "not recorded"
    note = (f"every method was given the perceived frames of level {level}: mean frame error "
            f"{pos:.2f} mm and {yaw:.2f} deg over the trials" if levels and math.isfinite(pos)
            else f"every method was given the perceived frames of level {level}" if levels else
            "these rows carry no perception level (written before lfd's perception model: "
            "the frames were exact)")
    plants = ([str(x) for x in pd.unique(trials["plant"]) if str(x) not in ("", "nan")]
              if "plant" in trials else [])
    note += (f"; the robot was the plant {', '.join(f'`{p}`' for p in plants)} (the page *A robot "
             "that is not its model*)" if plants else
             "; these rows carry no plant level (written before lfd's plant levels: the robot "
             "was its controller's model)")
    return {"perception_level": Md(level), "perception_pos_mm": pos,
            "perception_yaw_deg": yaw, "perception_note": Md(note)}


def _mean_col(trials, col: str) -> float:
    if col not in trials:
        return math.nan
    v = pd.to_numeric(trials[col], errors="coerce").to_numpy(dtype=float)
    v = v[np.isfinite(v)]
    return float(v.mean()) if v.size else math.nan


def compare_with_paper(summary, alpha: float = 0.05,
                       methods: Sequence[str] = TABLE2_METHODS) -> object:
    """Per (skill, method) cell of the ``methods`` that ``summary`` has: our successes/trials,
    rate and Wilson 95 % interval, the paper's row (``paper_row``, :data:`PAPER_ROWS`: its
    "ours" for both our ``paper`` and ``ours``) and count out of 10 with its own Wilson
    interval, whether the paper's rate lies in our interval, and Fisher's exact test
    (two-sided) of the two counts: ``p_fisher`` and ``verdict`` ("consistent" if
    ``p_fisher >= alpha``, else "lfd higher" or "lfd lower"). "N/A" cells (no manual program)
    and methods the paper has no row for are left out."""
    rows = []
    for s in TABLE2_SKILLS:
        for m in present_methods(summary, methods):
            r = _cell(summary, s, m)
            p = paper_count(m, s)
            if _na(r) or p is None:
                continue
            k, n = int(r["successes"]), int(r["trials"])
            plo, phi = wilson_interval(p, PAPER_TRIALS)
            pv = float(fisher_exact([[k, n - k], [p, PAPER_TRIALS - p]])[1])
            rate, prate = k / n, p / PAPER_TRIALS
            verdict = ("consistent" if pv >= alpha else
                       "lfd higher" if rate > prate else "lfd lower")
            rows.append({"skill": s, "method": m, "paper_row": PAPER_ROWS[m],
                         "successes": k, "trials": n, "rate": rate,
                         "ci_low": float(r["ci_low"]), "ci_high": float(r["ci_high"]),
                         "paper": p, "paper_rate": prate, "paper_ci_low": plo,
                         "paper_ci_high": phi,
                         "paper_in_ci": bool(r["ci_low"] - 1e-12 <= prate
                                             <= r["ci_high"] + 1e-12),
                         "p_fisher": pv, "verdict": verdict})
    return pd.DataFrame(rows, columns=["skill", "method", "paper_row", "successes", "trials",
                                       "rate", "ci_low", "ci_high", "paper", "paper_rate",
                                       "paper_ci_low", "paper_ci_high", "paper_in_ci",
                                       "p_fisher", "verdict"])


def comparison_display(compare) -> object:
    """:func:`compare_with_paper` as the *Many trials* page shows it: labelled cells, counts as
    ``k/n``, intervals as ``[lo, hi]``, the paper's row named, indexed by (skill, method)."""
    c = compare
    show = c.assign(
        skill=c["skill"].map(SKILL_LABELS), method=c["method"].map(METHOD_LABELS),
        lfd=[f"{k}/{t}" for k, t in zip(c["successes"], c["trials"], strict=True)],
        **{"lfd 95 % CI": [f"[{a:.2f}, {b:.2f}]"
                           for a, b in zip(c["ci_low"], c["ci_high"], strict=True)],
           "paper's row": c["paper_row"].map(_PAPER_ROW_LABELS),
           "paper": [f"{k}/{PAPER_TRIALS}" for k in c["paper"]],
           "paper 95 % CI": [f"[{a:.2f}, {b:.2f}]"
                             for a, b in zip(c["paper_ci_low"], c["paper_ci_high"], strict=True)]})
    return show[["skill", "method", "lfd", "rate", "lfd 95 % CI", "paper's row", "paper",
                 "paper 95 % CI", "paper_in_ci", "p_fisher", "verdict"]].round(3).set_index(
        ["skill", "method"])


#: The paper's own names of its rows.
_PAPER_ROW_LABELS = {"pose": "Pose-based", "replay": "Demo-replay", "ours": "Ours",
                     "manual": "Manual"}


def wilson_half_width(k: int, n: int) -> float:
    """Half width of the Wilson 95 % interval of ``k`` successes in ``n``, in percentage
    points."""
    lo, hi = wilson_interval(k, n)
    return 50 * (hi - lo)


# --- the deviations of ours from the paper -------------------------------------------------------
def load_ablations(path: str | os.PathLike | None = None):
    """``(per-trial rows, record)`` of the stored ablation sweep (``data/results/ablations.*``
    of the working directory, else of the repository; ``path``: a file stem), or None if it is
    not there (a page then says "not measured")."""
    if path is None:
        cwd = Path("data/results")
        d = cwd if (cwd / f"{ABLATIONS_NAME}.csv").exists() else _repo_root() / "data" / "results"
        name = ABLATIONS_NAME
    else:
        p = Path(path)
        p = p.with_suffix("") if p.suffix in (".csv", ".json") else p
        d, name = p.parent, p.name
    if not ((d / f"{name}.csv").exists() and (d / f"{name}.json").exists()):
        return None
    return load_sweep(name, d)


def ablation_counts(ablations, method: str, reference: str = "ours") -> str | None:
    """Successes of ablation ``method`` against ``reference`` per skill of the ablation sweep
    (``Press-PCB 0/20 (ours 20/20); ...``), or None if the sweep has no trials of it."""
    if ablations is None or method is None:
        return None
    a = ablations[ablations["applicable"].astype(bool)]
    parts = []
    for s in TABLE2_SKILLS:
        g = a[(a["skill"] == s) & (a["method"] == method)]
        if not len(g):
            continue
        ref = a[(a["skill"] == s) & (a["method"] == reference)]
        k = int(g["success"].astype(bool).sum())
        part = f"{SKILL_LABELS[s]} {k}/{len(g)}"
        if len(ref):
            part += f" ({reference} {int(ref['success'].astype(bool).sum())}/{len(ref)})"
        parts.append(part)
    return "; ".join(parts) if parts else None


def deviations_table(ablations=None, deviations: Sequence[Deviation] = DEVIATIONS,
                     extra: Mapping | None = None) -> object:
    """Where ``ours`` departs from the paper's text (:data:`lfd.eval.methods.DEVIATIONS`): the
    option, what the paper says, what ours does, why, the ablation that measures it and, if the
    ablation sweep's per-trial rows ``ablations`` (:func:`load_ablations`, or its pair) have its
    trials, its successes beside ours' on the same scenes (:func:`ablation_counts`); "not
    measured" otherwise. Each of these is one of the differences between the rows ``paper`` and
    ``ours``. ``extra``: ablation name -> per-trial rows of another sweep that measures it
    beside ``ours`` on the same scenes (the execution candidates of the page *A robot that is not
    its model*, :attr:`lfd.paper.robot_model.PlantResults.candidates`)."""
    if isinstance(ablations, tuple):
        ablations = ablations[0]
    extra = {} if extra is None else extra
    rows = []
    for d in deviations:
        counts = ablation_counts(extra.get(d.ablation, ablations), d.ablation)
        rows.append({"option": d.option, "the paper": d.paper, "ours": d.ours, "why": d.reason,
                     "ablation": f"`{d.ablation}`" if d.ablation else "none",
                     "ablation vs ours": counts or "not measured"})
    return pd.DataFrame(rows).set_index("option")


def ablations_note(ablations) -> Md:
    """Where the ablation counts of :func:`deviations_table` come from: the stored ablation
    sweep's trials per cell and its :func:`lfd.paper.provenance.provenance_note` (commit,
    seed, stale or not), or that there is no stored sweep (every ablation "not measured")."""
    if ablations is None:
        return Md("there is no stored ablation sweep (`data/results/ablations.*`), so no "
                  "ablation is measured here.")
    trials, meta = ablations
    n = meta.get("trials", "?")
    return Md(f"the stored ablation sweep `{meta.get('name', ABLATIONS_NAME)}`, {n} trials per "
              f"cell. {provenance_note(meta)}")


def shared_deviations_table(deviations: Sequence[Deviation] = SHARED_DEVIATIONS) -> object:
    """What both ``paper`` and ``ours`` do where the paper's text is silent or does not work
    literally in lfd's loop (:data:`lfd.eval.methods.SHARED_DEVIATIONS`): the option, what the
    paper says, what both do, why."""
    return pd.DataFrame([{"option": d.option, "the paper": d.paper, "both do": d.ours,
                          "why": d.reason} for d in deviations]).set_index("option")


# --- the pages' glue values ----------------------------------------------------------------------
#: The methods that ignore the demonstrated force (the paper's two baselines).
FORCE_BLIND: tuple[str, ...] = ("pose", "replay")
#: The rows that learn the force (the paper's method, as written and as lfd's variant).
FORCE_AWARE: tuple[str, ...] = ("paper", "ours")


def _k(cells, s: str, m: str) -> int | None:
    if (s, m) not in cells.index:
        return None
    k = cells.loc[(s, m), "successes"]
    return None if pd.isna(k) else int(k)


def failure_summary(summary, methods: Sequence[str] = TABLE2_METHODS) -> Md:
    """Which rows fail on which skill and why, from ``summary``: per method (that has
    failures) the skills with the count of failed trials and their reasons, e.g.
    ``Pose-based: Press-PCB 10/10 (`pins_not_seated` 10)``; "no row fails" if none does."""
    parts = []
    for m in present_methods(summary, methods):
        cells = []
        for s in TABLE2_SKILLS:
            r = _cell(summary, s, m)
            if _na(r) or int(r["successes"]) == int(r["trials"]):
                continue
            reasons = ", ".join(f"`{p.split(':')[0]}` {p.split(':')[1]}"
                                for p in str(r["failures"]).split(";") if ":" in p)
            cells.append(f"{SKILL_LABELS[s]} {int(r['trials']) - int(r['successes'])}/"
                         f"{int(r['trials'])} ({reasons})")
        if cells:
            parts.append(f"{METHOD_LABELS.get(m, m)}: {', '.join(cells)}")
    return Md("; ".join(parts) if parts else "no row fails")


def ordering_note(summary) -> Md:
    """On which skills every force-aware row (``paper``, ``ours``) that ``summary`` has
    succeeds more often than every force-blind one (``pose``, ``replay``), and on which not."""
    cells = summary.set_index(["skill", "method"])
    aware = present_methods(summary, FORCE_AWARE)
    blind = present_methods(summary, FORCE_BLIND)
    if not aware or not blind:
        return Md("the table lacks the rows to compare")
    above, not_above = [], []
    for s in TABLE2_SKILLS:
        a = [cells.loc[(s, m), "rate"] for m in aware]
        b = [cells.loc[(s, m), "rate"] for m in blind]
        (above if min(a) > max(b) else not_above).append(SKILL_LABELS[s])
    names = " and ".join(METHOD_LABELS[m] for m in aware)
    if not not_above:
        return Md(f"on every skill, {names} succeed more often than both force-blind baselines")
    if not above:
        return Md(f"on no skill do {names} both succeed more often than both force-blind "
                  f"baselines")
    return Md(f"{names} both succeed more often than both force-blind baselines on "
              f"{', '.join(above)}, not on {', '.join(not_above)}")


def _verdict_phrase(compare, skill: str, method: str) -> str:
    c = compare[(compare["skill"] == skill) & (compare["method"] == method)]
    if not len(c):
        return "not compared"
    r = c.iloc[0]
    word = {"consistent": "consistent with", "lfd higher": "significantly more than",
            "lfd lower": "significantly fewer than"}[r["verdict"]]
    return (f"{word} the paper's {r['paper']}/{PAPER_TRIALS} (Fisher's exact test, "
            f"p = {r['p_fisher']:.2g})")


def _cells_phrase(d) -> Md:
    return Md("; ".join(
        f"{METHOD_LABELS[r.method]} on {SKILL_LABELS[r.skill]} ({r.successes}/{r.trials} against "
        f"the paper's {_PAPER_ROW_LABELS[r.paper_row]} {r.paper}/{PAPER_TRIALS}, "
        f"p = {r.p_fisher:.2g})" for r in d.itertuples()) if len(d) else "none")


def _fisher(a, b) -> float:
    return float(fisher_exact([[int(a["successes"]), int(a["trials"] - a["successes"])],
                               [int(b["successes"]), int(b["trials"] - b["successes"])]])[1])


def paper_vs_ours(summary) -> Md:
    """Per skill, the row ``paper`` against ``ours`` (Fisher's exact test of the two counts on
    the same scenes), or that the summary has no ``paper`` row."""
    cells = summary.set_index(["skill", "method"])
    if "paper" not in set(summary["method"]):
        return Md("this sweep has no `paper` row, so the two cannot be compared here")
    parts = []
    for s in TABLE2_SKILLS:
        a, b = cells.loc[(s, "paper")], cells.loc[(s, "ours")]
        parts.append(f"{SKILL_LABELS[s]}: paper {int(a['successes'])}/{int(a['trials'])}, "
                     f"ours {int(b['successes'])}/{int(b['trials'])} (p = {_fisher(a, b):.2g})")
    return Md("; ".join(parts))


def many_trials_values(res: SuccessResults, compare) -> dict:
    """Every value the *Many trials* page glues into its text, from the sweep ``res`` and its
    :func:`compare_with_paper` (``compare``), for the rows the sweep has: ours' totals and
    weakest cell, the paper's method as written against ours, the force-blind baselines on the
    forceful skills and on Slide-Peg, the manual programs, the rows that fail and why, the
    interval widths at the sweep's and the paper's number of trials, the verdicts against the
    paper, ours against manual (Fisher's exact test), the perception level, the missing rows
    and the cost. Numbers are plain values, phrases :class:`lfd.paper.glue.Md`."""
    n = res.meta["trials"]
    cells = res.summary.set_index(["skill", "method"])
    ours = cells.xs("ours", level="method").loc[list(TABLE2_SKILLS)]
    worst = ours["rate"].idxmin()
    base = cells[cells.index.get_level_values("method").isin(FORCE_BLIND)]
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
         "man_ins": 100 * man.loc["insert_shaft", "rate"],
         "man_peg": 100 * man.loc["slide_peg", "rate"],
         "half10": wilson_half_width(9, 10), "halfn": wilson_half_width(round(0.9 * n), n)}
    peg = []
    for m in present_methods(res.summary, FORCE_BLIND):
        r = cells.loc[("slide_peg", m)]
        peg.append(f"{METHOD_LABELS[m]} {int(r['successes'])}/{int(r['trials'])} "
                   f"({100 * r['ci_low']:.0f}-{100 * r['ci_high']:.0f} %)")
    peg_hi = max(float(cells.loc[("slide_peg", m), "ci_low"])
                 for m in present_methods(res.summary, FORCE_BLIND))
    v["base_peg"] = Md(", ".join(peg) + (
        ": above their intervals on the three other skills" if 100 * peg_hi
        > v["base_forceful_hi"] else ""))
    if "paper" in set(res.summary["method"]):
        pr = cells.xs("paper", level="method").loc[list(TABLE2_SKILLS)]
        pw = pr["rate"].idxmin()
        v["paper_text"] = Md(
            f"The paper's method **as written** (`paper`) succeeds in "
            f"{int(pr['successes'].sum())} of {int(pr['trials'].sum())} trials; its lowest cell "
            f"is {SKILL_LABELS[pw]} at {100 * pr.loc[pw, 'rate']:.0f} % "
            f"({100 * pr.loc[pw, 'ci_low']:.0f}-{100 * pr.loc[pw, 'ci_high']:.0f} %).")
    else:
        v["paper_text"] = Md("This sweep has no `paper` row (the paper's method as written), "
                             "see the warning at the top.")
    v["paper_vs_ours"] = paper_vs_ours(res.summary)
    v["fail_rows"] = failure_summary(res.summary)
    for k in (9, 6):
        lo, hi = wilson_interval(k, 10)
        v[f"ci{k}_lo"], v[f"ci{k}_hi"] = 100 * lo, 100 * hi
    v["n_cells"] = len(compare)
    for key, verdict in (("n_consistent", "consistent"), ("n_higher", "lfd higher"),
                         ("n_lower", "lfd lower")):
        v[key] = int((compare["verdict"] == verdict).sum())
    v["higher_cells"] = _cells_phrase(compare[compare["verdict"] == "lfd higher"])
    v["lower_cells"] = _cells_phrase(compare[compare["verdict"] == "lfd lower"])
    ours_vs = []
    for s in ("insert_shaft", "slide_peg"):
        a, b = cells.loc[(s, "ours")], cells.loc[(s, "manual")]
        ours_vs.append(f"{SKILL_LABELS[s]}: ours {int(a['successes'])}/{int(a['trials'])}, "
                       f"manual {int(b['successes'])}/{int(b['trials'])} (p = {_fisher(a, b):.2g})")
    v["ours_vs_manual"] = Md("; ".join(ours_vs))
    v["missing_note"] = missing_note(res.meta)
    v.update(perception_values(res.trials))
    v["trial_s"] = float(np.nanmedian(res.trials["wall_s"]))
    v["sweep_h"] = res.meta["wall_s"] / 3600
    return v


def median_metric(trials, skill: str, method: str, key: str) -> float:
    """Median of one metric of the check over the trials of a cell (NaN if it has none)."""
    g = trials[(trials["skill"] == skill) & (trials["method"] == method)]
    vals = [v for v in (_metric(m, key) for m in g["metrics"]) if v is not None]
    return float(np.median(vals)) if vals else math.nan


def _below(value: float, threshold: float) -> str:
    return "below" if value < threshold else "above"


def table2_values(res: SuccessResults, compare) -> dict:
    """Every value the *Table II* page glues into its text (except :func:`peg_mechanism`), from
    the run ``res`` and its :func:`compare_with_paper` (``compare``): the counts per cell
    (``k_<method>_<skill>``), the totals of ``paper``, ``ours`` and the force-blind baselines
    beside the paper's, which rows fail where and why, the ordering of the rows, the agreement
    with the paper, the Wilson intervals of 9/10 and 0/10, the cells that differ, the median
    force-dependent metrics per method (``f_pcb_``, ``latch_``, ``plunger_``,
    ``washer_<method>``) and whether the baselines' press force is below what the pins need,
    the scenes' thresholds (:mod:`lfd.sim.tasks.params`), what the baselines' failures on
    Mount-Gear are, the verdict on demo-replay's Slide-Peg, the sensitivity run, the
    perception and the provenance of the run. Numbers are plain values, phrases
    :class:`lfd.paper.glue.Md`."""
    cells = res.summary.set_index(["skill", "method"])
    n = res.meta["trials"]
    methods = present_methods(res.summary, TABLE2_METHODS + SENSITIVITY_METHODS)
    v = {}
    for s in TABLE2_SKILLS:
        for m in methods:
            k = _k(cells, s, m)
            if k is not None:
                v[f"k_{m.replace('-', '_')}_{s}"] = k
    ours = [int(cells.loc[(s, "ours"), "successes"]) for s in TABLE2_SKILLS]
    paper = [int(cells.loc[(s, "paper"), "successes"]) for s in TABLE2_SKILLS]
    base = [(s, m) for s in TABLE2_SKILLS for m in FORCE_BLIND]
    forceful = [c for c in base if c[0] != "slide_peg"]
    v.update({"seed": res.meta["seed"], "seed_drawn": Md(str(res.meta.get("seed_drawn")
                                                             or "not recorded")),
              "n_per_cell": n, "n_row": 4 * n, "n_base": 8 * n,
              "n_base_forceful": 6 * n, "ours_min": min(ours), "ours_total": sum(ours),
              "paper_min": min(paper), "paper_total": sum(paper),
              "paper_ours_total": sum(PAPER_TABLE2["ours"].values()),
              "paper_ours_n": 4 * PAPER_TRIALS,
              "base_total": sum(int(cells.loc[c, "successes"]) for c in base),
              "paper_base_total": sum(PAPER_TABLE2[m][s] for s, m in base),
              "paper_base_n": 8 * PAPER_TRIALS, "paper_base_forceful_n": 6 * PAPER_TRIALS,
              "base_forceful_total": sum(int(cells.loc[c, "successes"]) for c in forceful),
              "paper_base_forceful_total": sum(PAPER_TABLE2[m][s] for s, m in forceful),
              "paper_man_ins": PAPER_TABLE2["manual"]["insert_shaft"],
              "paper_man_peg": PAPER_TABLE2["manual"]["slide_peg"],
              "n_cells": len(compare),
              "n_consistent": int((compare["verdict"] == "consistent").sum()),
              "n_in_ci": int(compare["paper_in_ci"].sum()),
              "ci9_lo": wilson_interval(9, 10)[0], "ci9_hi": wilson_interval(9, 10)[1],
              "ci0_hi": wilson_interval(0, 10)[1]})
    v["diff_cells"] = Md("; ".join(
        f"{METHOD_LABELS[r.method]} on {SKILL_LABELS[r.skill]}: {r.successes}/{r.trials}"
        f" here, {r.paper}/{PAPER_TRIALS} in the paper's {_PAPER_ROW_LABELS[r.paper_row]} row "
        f"(p = {r.p_fisher:.3f})"
        for r in compare[compare["verdict"] != "consistent"].itertuples()) or "none")
    v["fail_rows"] = failure_summary(res.summary)
    v["order_note"] = ordering_note(res.summary)
    v["paper_vs_ours"] = paper_vs_ours(res.summary)
    t = res.trials
    for m in methods:
        key = m.replace("-", "_")
        if m != "manual":
            v[f"f_pcb_{key}"] = median_metric(t, "press_pcb", m, "peak_force")
            v[f"latch_{key}"] = median_metric(t, "mount_gear", m, "latch_travel_mm")
        v[f"plunger_{key}"] = median_metric(t, "insert_shaft", m, "plunger_travel_mm")
        v[f"washer_{key}"] = median_metric(t, "slide_peg", m, "washer_travel_mm")
    v.update({"pcb_need": 2 * P.PCB_PIN_FORCE, "pcb_damage": P.PCB_DAMAGE_FORCE,
              "pcb_travel": 1e3 * P.PCB_TRAVEL, "click_force": P.SHAFT_CLICK_FORCE,
              "click_done": 1e3 * P.SHAFT_CLICK_DONE, "mount_latch": P.MOUNT_LATCH_FORCE,
              "peg_latch": P.PEG_LATCH_FORCE, "peg_click": 1e3 * P.PEG_LATCH_CLICK,
              "spread": 100 * P.BREAKAWAY_SPREAD, "k_default": float(DEFAULT_K[2])})
    rel = {m: _below(v[f"f_pcb_{m}"], v["pcb_need"]) for m in FORCE_BLIND}
    v["pcb_base_vs_need"] = Md("both below it" if set(rel.values()) == {"below"} else
                               " and ".join(f"{METHOD_LABELS[m]} {r} it"
                                            for m, r in rel.items()))
    mg = t[(t["skill"] == "mount_gear") & t["method"].isin(FORCE_BLIND)]
    mg_fail = mg[~mg["success"].astype(bool)]
    mg_reasons = mg_fail["reason"].value_counts()
    v["mount_note"] = Md(
        "every failure of the two is `not_seated`: the gear reaches the end of the tunnel but "
        "the pose-only reference at the default stiffness does not push the seat latch"
        if len(mg_fail) and set(mg_reasons.index) == {"not_seated"} else
        "their failures are " + ", ".join(f"`{r}` {c}" for r, c in mg_reasons.items())
        if len(mg_fail) else "they do not fail here")
    v["replay_peg_verdict"] = Md(_verdict_phrase(compare, "slide_peg", "replay"))
    v["stiff_note"] = stiffness_note(res.summary)
    k_stiff = np.diag(EXECUTION_STIFFNESS["pose-stiff"])
    v["stiff_k_trans"], v["stiff_k_rot"] = float(k_stiff[0]), float(k_stiff[3])
    v.update(perception_values(t))
    v["build_note"] = build_note(res.meta)
    v["run_s"] = res.meta["wall_s"]
    v["n_trials"] = int(t["applicable"].sum())
    return v


def stiffness_note(summary, method: str = "pose-stiff", reference: str = "pose") -> Md:
    """What the sensitivity run says: per skill, ``method``'s successes beside
    ``reference``'s on the same scenes, and whether stiffness alone changed any count."""
    have = set(summary["method"])
    if method not in have or reference not in have:
        return Md(f"this run has no `{method}` trials")
    cells = summary.set_index(["skill", "method"])
    parts, up = [], []
    for s in TABLE2_SKILLS:
        a, b = cells.loc[(s, method)], cells.loc[(s, reference)]
        parts.append(f"{SKILL_LABELS[s]} {int(a['successes'])}/{int(a['trials'])} "
                     f"(pose-based {int(b['successes'])}/{int(b['trials'])})")
        if int(a["successes"]) > int(b["successes"]):
            up.append(SKILL_LABELS[s])
    return Md("; ".join(parts) + (
        f". The stiffer pose-based skill succeeds more often on {', '.join(up)}"
        if up else ". Stiffness alone does not raise the pose-based skill's count on any "
        "skill"))


def peg_mechanism_text(seed: int | None, contact: Mapping | None) -> Md:
    """How the replay pushed the washer of Slide-Peg, from :func:`peak_contact` of its first
    successful trial (scene ``seed``): beyond its set-point (the arm's momentum pushes) or
    short of it (the spring pushes); that no replay succeeded if ``seed`` is None."""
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
METHOD_COLORS = {"pose": "tab:orange", "replay": "tab:purple", "paper": "tab:red",
                 "ours": "tab:blue", "manual": "tab:green", "pose-stiff": "tab:brown"}


def plot_rates(summary, ax=None, paper: bool = True, title: str | None = None,
               methods: Sequence[str] = TABLE2_METHODS):
    """Success rate per skill (groups) and method (colours; the ``methods`` that ``summary``
    has) with its Wilson 95 % interval as bars; the paper's rate (out of 10, :func:`paper_count`:
    its "ours" beside both ``paper`` and ``ours``) as a black cross beside each point; "N/A"
    cells marked. Returns the figure."""
    if ax is None:
        fig, ax = plt.subplots(figsize=(9.0, 4.0), layout="constrained")
    else:
        fig = ax.figure
    ms = present_methods(summary, methods)
    width = 0.8 / max(len(ms), 1)
    crosses = False
    for j, m in enumerate(ms):
        xs, ys, lo, hi, px, py = [], [], [], [], [], []
        for i, s in enumerate(TABLE2_SKILLS):
            x = i + (j - (len(ms) - 1) / 2) * width
            r = _cell(summary, s, m)
            if _na(r):
                ax.text(x, 0.02, "N/A", ha="center", va="bottom", fontsize=7, rotation=90,
                        color=METHOD_COLORS.get(m, "k"))
                continue
            xs.append(x)
            ys.append(float(r["rate"]))
            lo.append(float(r["rate"]) - float(r["ci_low"]))
            hi.append(float(r["ci_high"]) - float(r["rate"]))
            if paper_count(m, s) is not None:
                px.append(x + 0.3 * width)
                py.append(paper_count(m, s) / PAPER_TRIALS)
        n = _trials_label(summary, m)
        ax.errorbar(xs, ys, yerr=[lo, hi], fmt="o", color=METHOD_COLORS.get(m, "k"), capsize=3,
                    label=f"{METHOD_LABELS.get(m, m)}, {n}")
        if paper and px:
            ax.plot(px, py, "x", color="k", ms=6, mew=1.5,
                    label=None if crosses else "paper (out of 10)")
            crosses = True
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
