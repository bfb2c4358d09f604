"""DataFrame views of the evaluation floor's tables, for the book's pages and :mod:`lfd.paper`.

:mod:`lfd.eval` keeps its tables as plain lists of dicts (rows) and writes them with the
:mod:`csv` and :mod:`json` modules; only this floor uses pandas. Every function here has the
name and signature of the :mod:`lfd.eval` function it wraps and returns what that function
returned before the evaluation floor dropped pandas: the same DataFrames (columns, dtypes,
``Int64`` successes with ``<NA>`` where a method does not apply), so pages and tests read as
before.

At the top level, the sweeps of :mod:`lfd.eval.sweeps` and the trials of :mod:`lfd.eval.trials`:
:func:`summarize`, :func:`trial_frame`, :func:`run_sweep`, :func:`load_sweep`, :func:`run_trials`.

The namespaces :data:`new_poses`, :data:`ablations` and :data:`assembly` stand for the eval
modules of those names: their table functions return DataFrames, and every other name is the
eval module's own (``tables.new_poses.Offset is lfd.eval.new_poses.Offset``), so a page can
``from lfd.paper.tables import new_poses as G`` and use ``G`` as it used the eval module.
"""

from __future__ import annotations

import types
from collections.abc import Callable, Mapping, Sequence

import pandas as pd

from lfd.eval import ablations as eval_ablations
from lfd.eval import assembly as eval_assembly
from lfd.eval import new_poses as eval_new_poses
from lfd.eval import sweeps as eval_sweeps
from lfd.eval import trials as eval_trials
from lfd.sim.datasets import TABLE_I_M
from lfd.skill import TABLE_I

__all__ = ["to_frame", "records", "summarize", "trial_frame", "run_sweep", "load_sweep",
           "run_trials", "new_poses", "ablations", "assembly"]


def to_frame(rows: Sequence[Mapping], columns: Sequence[str] | None = None,
             nullable_int: Sequence[str] = ("successes",)) -> pd.DataFrame:
    """DataFrame of ``rows`` (``columns`` in that order, default the keys in order of first
    appearance); the ``nullable_int`` columns present become pandas' ``Int64`` (``<NA>`` for
    None)."""
    df = pd.DataFrame(list(rows), columns=None if columns is None else list(columns))
    for c in nullable_int:
        if c in df:
            df[c] = df[c].astype("Int64")
    return df


def records(df: pd.DataFrame | Sequence[Mapping]) -> list[dict]:
    """The rows of a DataFrame as dicts (a list of rows is returned as a list)."""
    if isinstance(df, pd.DataFrame):
        return df.to_dict(orient="records")
    return [dict(r) for r in df]


# ---------------------------------------------------------------------------------------------
# lfd.eval.sweeps and lfd.eval.trials
# ---------------------------------------------------------------------------------------------
def summarize(df, confidence: float = 0.95) -> pd.DataFrame:
    """:func:`lfd.eval.sweeps.summarize` as a DataFrame (``successes`` as ``Int64``)."""
    return to_frame(eval_sweeps.summarize(records(df), confidence), eval_sweeps.SUMMARY_COLUMNS)


def trial_frame(out: Sequence, cells: Sequence[tuple[str, str]]) -> pd.DataFrame:
    """:func:`lfd.eval.sweeps.trial_frame` as a DataFrame (columns
    :data:`~lfd.eval.sweeps.TRIAL_COLUMNS`)."""
    return to_frame(eval_sweeps.trial_frame(out, cells), eval_sweeps.TRIAL_COLUMNS)


def run_sweep(name: str, skills: Sequence[str], methods: Sequence[str], trials: int,
              seed: int = 0, *, n_jobs: int = -1, scheduler=None, progress: bool = True,
              results_dir=None, on_error: str = "raise") -> tuple[pd.DataFrame, pd.DataFrame]:
    """:func:`lfd.eval.sweeps.run_sweep`: ``(summary, trials)`` as DataFrames."""
    summary, rows = eval_sweeps.run_sweep(name, skills, methods, trials, seed, n_jobs=n_jobs,
                                          scheduler=scheduler, progress=progress,
                                          results_dir=results_dir, on_error=on_error)
    return (to_frame(summary, eval_sweeps.SUMMARY_COLUMNS),
            to_frame(rows, eval_sweeps.TRIAL_COLUMNS))


def _csv_columns(path) -> list[str]:
    columns, _ = eval_sweeps.read_csv_rows(path)
    return columns


def load_sweep(name: str, results_dir=None) -> tuple[pd.DataFrame, dict]:
    """:func:`lfd.eval.sweeps.load_sweep`: ``(trials DataFrame, metadata dict)``."""
    rows, meta = eval_sweeps.load_sweep(name, results_dir)
    d = eval_sweeps.DEFAULT_DIR if results_dir is None else results_dir
    columns = rows[0].keys() if rows else _csv_columns(f"{d}/{name}.csv")
    return to_frame(rows, list(columns), ()), meta


def run_trials(skills: Sequence[str], methods: Sequence[str], trials: int, seed: int = 0,
               out_csv: str | None = None, n_jobs: int = 1, progress: bool = True,
               scheduler=None) -> tuple[pd.DataFrame, list[dict]]:
    """:func:`lfd.eval.trials.run_trials`: ``(summary DataFrame, per-trial records)``."""
    rows, recs = eval_trials.run_trials(skills, methods, trials, seed, out_csv, n_jobs,
                                        progress, scheduler)
    return to_frame(rows, eval_trials.SUMMARY_COLUMNS), recs


# ---------------------------------------------------------------------------------------------
# Namespaces standing for lfd.eval.new_poses, lfd.eval.ablations, lfd.eval.assembly
# ---------------------------------------------------------------------------------------------
class _Frames(types.SimpleNamespace):
    """The DataFrame functions given as keywords; any other name is looked up in ``module``."""

    def __init__(self, module: types.ModuleType, **frames: Callable):
        super().__init__(**frames)
        object.__setattr__(self, "_module", module)

    def __getattr__(self, name: str):
        return getattr(object.__getattribute__(self, "_module"), name)

    def __dir__(self):
        return sorted(set(dir(object.__getattribute__(self, "_module"))) | set(vars(self)))

    def __repr__(self) -> str:
        return f"<DataFrame view of {object.__getattribute__(self, '_module').__name__}>"


# --- new part poses --------------------------------------------------------------------------
def _np_summarize(df, confidence: float = 0.95) -> pd.DataFrame:
    """:func:`lfd.eval.new_poses.summarize` as a DataFrame."""
    return to_frame(eval_new_poses.summarize(records(df), confidence),
                    eval_new_poses.SUMMARY_COLUMNS)


def _np_success_curves(summary: pd.DataFrame) -> pd.DataFrame:
    """The two curves of each (skill, method) in one tidy DataFrame: ``axis`` ``"shift"`` (rows
    with yaw 0, ``level`` = shift in cm) and ``"yaw"`` (rows with shift 0, ``level`` = yaw in
    deg); the zero offset belongs to both. Not-applicable cells are dropped."""
    s = summary[summary["successes"].notna()]
    a = s[s["yaw_deg"] == 0].assign(axis="shift", level=lambda d: 100.0 * d["shift_m"])
    b = s[s["shift_m"] == 0].assign(axis="yaw", level=lambda d: d["yaw_deg"])
    return pd.concat([a, b], ignore_index=True).sort_values(
        ["axis", "skill", "method", "level"], kind="stable").reset_index(drop=True)


def _np_run_new_poses(*args, **kwargs) -> tuple[pd.DataFrame, pd.DataFrame]:
    """:func:`lfd.eval.new_poses.run_new_poses`: ``(summary, trials)`` as DataFrames."""
    summary, rows = eval_new_poses.run_new_poses(*args, **kwargs)
    return (to_frame(summary, eval_new_poses.SUMMARY_COLUMNS),
            to_frame(rows, eval_new_poses.TRIAL_COLUMNS))


def _np_load_new_poses(out_dir=None, name: str = eval_new_poses.NAME
                       ) -> tuple[pd.DataFrame, dict]:
    """:func:`lfd.eval.new_poses.load_new_poses`: ``(trials DataFrame, metadata)``."""
    rows, meta = eval_new_poses.load_new_poses(out_dir, name)
    return to_frame(rows, list(rows[0]) if rows else eval_new_poses.TRIAL_COLUMNS, ()), meta


def _np_reach_map(skill: str, seed: int, xs, ys, yaw_deg: float = 0.0) -> pd.DataFrame:
    """:func:`lfd.eval.new_poses.reach_map` as a DataFrame ``x, y, reason,
    joint_limit_margin_rad``."""
    return pd.DataFrame(eval_new_poses.reach_map(skill, seed, xs, ys, yaw_deg))


def _np_frame_weights(skill: str, variant: str = "ours") -> pd.DataFrame:
    """:func:`lfd.eval.new_poses.frame_weights` as a DataFrame ``component, w_pos, w_rot``."""
    w = eval_new_poses.frame_weights(skill, variant)
    return pd.DataFrame({"component": pd.array(w["component"], dtype="int64"),
                         "w_pos": w["w_pos"], "w_rot": w["w_rot"]})


def _np_sweep_frame_weights(meta: dict, skill: str) -> pd.DataFrame:
    """:func:`lfd.eval.new_poses.sweep_frame_weights` as a DataFrame."""
    rec = meta.get("frame_weights", {}).get(skill)
    return pd.DataFrame(rec) if rec else _np_frame_weights(skill, "ours")


#: :mod:`lfd.eval.new_poses` with DataFrames.
new_poses = _Frames(eval_new_poses, summarize=_np_summarize, success_curves=_np_success_curves,
                    run_new_poses=_np_run_new_poses, load_new_poses=_np_load_new_poses,
                    reach_map=_np_reach_map, frame_weights=_np_frame_weights,
                    sweep_frame_weights=_np_sweep_frame_weights)


# --- ablations -------------------------------------------------------------------------------
#: Columns of :func:`lfd.eval.ablations.variant_summary`, in order.
VARIANT_COLUMNS = [*eval_sweeps.SUMMARY_COLUMNS, "group", "value", "table1_N", "table1_M"]


def _ab_run_ablations(*args, **kwargs) -> tuple[pd.DataFrame, pd.DataFrame, pd.DataFrame]:
    """:func:`lfd.eval.ablations.run_ablations`: ``(summary, trials, learning)`` DataFrames."""
    summary, rows, learning = eval_ablations.run_ablations(*args, **kwargs)
    learning_df = pd.DataFrame(learning)
    return (to_frame(summary, eval_sweeps.SUMMARY_COLUMNS),
            to_frame(rows, eval_sweeps.TRIAL_COLUMNS), learning_df)


def _ab_load_ablations(name: str = "ablations", results_dir=None
                       ) -> tuple[pd.DataFrame, pd.DataFrame, dict]:
    """:func:`lfd.eval.ablations.load_ablations`: ``(trials, learning, meta)``."""
    rows, learning, meta = eval_ablations.load_ablations(name, results_dir)
    trials_df = to_frame(rows, list(rows[0]) if rows else eval_sweeps.TRIAL_COLUMNS, ())
    return trials_df, pd.DataFrame(learning), meta


def _ab_variant_summary(trials_df) -> pd.DataFrame:
    """:func:`lfd.eval.ablations.variant_summary` as a DataFrame."""
    return to_frame(eval_ablations.variant_summary(records(trials_df)), VARIANT_COLUMNS)


def _ab_curve_summary(trials_df, group: str) -> pd.DataFrame:
    """:func:`lfd.eval.ablations.curve_summary` as a DataFrame."""
    return to_frame(eval_ablations.curve_summary(records(trials_df), group), VARIANT_COLUMNS)


def _ab_learning_curve(learning: pd.DataFrame, group: str,
                       skills: Sequence[str] | None = None) -> pd.DataFrame:
    """:func:`lfd.eval.ablations.learning_curve` on the learning DataFrame: its rows (with its
    columns and dtypes) of the N or M curve plus ``ours``, with ``value``, sorted by value."""
    if group not in ("N", "M"):
        raise ValueError(f"group must be 'N' or 'M', got {group!r}")
    ablation, ref = eval_ablations.ablation, eval_ablations.REFERENCE
    lrn = learning[learning["error"].fillna("") == ""] if "error" in learning else learning
    if skills is None:
        skills = list(dict.fromkeys(lrn.loc[lrn["group"] == group, "skill"]))
    out = lrn[lrn["skill"].isin(skills) & lrn["method"].map(
        lambda m: m == ref or ablation(m).group == group)].copy()
    table = {s: (TABLE_I[s][1] if group == "N" else TABLE_I_M[s]) for s in skills}
    out["value"] = [table[s] if m == ref else ablation(m).value
                    for s, m in zip(out["skill"], out["method"], strict=True)]
    out["value"] = out["value"].astype(int)
    return out.sort_values(["skill", "value"], kind="stable").reset_index(drop=True)


def _ab_compare_to_reference(trials_df) -> pd.DataFrame:
    """:func:`lfd.eval.ablations.compare_to_reference` as a DataFrame."""
    return pd.DataFrame(eval_ablations.compare_to_reference(records(trials_df)),
                        columns=["skill", "method", "group", "ours", "variant", "delta_rate",
                                 "fisher_p"])


def _ab_choose_objective(trials_df, alpha: float = 0.05) -> dict:
    """:func:`lfd.eval.ablations.choose_objective` of a trials DataFrame."""
    return eval_ablations.choose_objective(records(trials_df), alpha)


#: :mod:`lfd.eval.ablations` with DataFrames.
ablations = _Frames(eval_ablations, run_ablations=_ab_run_ablations,
                    load_ablations=_ab_load_ablations, variant_summary=_ab_variant_summary,
                    curve_summary=_ab_curve_summary, learning_curve=_ab_learning_curve,
                    compare_to_reference=_ab_compare_to_reference,
                    choose_objective=_ab_choose_objective)


# --- the assembly chain ----------------------------------------------------------------------
def _as_table(result) -> pd.DataFrame:
    """Per-skill outcomes of an :class:`lfd.eval.assembly.AssemblyResult` as a DataFrame
    (index: skill)."""
    return pd.DataFrame(result.rows()).set_index("skill")


#: :mod:`lfd.eval.assembly` with DataFrames (``table(result)``: the chain's outcomes).
assembly = _Frames(eval_assembly, table=_as_table)
