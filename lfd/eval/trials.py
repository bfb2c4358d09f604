"""Seeded evaluation trials of skills x methods in the simulated workcell (paper Table II).

A *method* is a callable ``method(task, seed) -> dict | None`` registered under a name in the
registry :data:`lfd.eval.methods.METHODS` (also reachable as :data:`METHODS` here): it drives
``task.world`` through the skill (for ``task.T`` seconds); the evaluator then holds the last
command for ``task.settle`` seconds and calls ``task.check()``: success and failure come from
the physics of the scene only. Registered here: ``oracle`` (:mod:`lfd.sim.oracle`, true part
poses) and ``pose-oracle`` (replay of the poses the oracle's own run of the *same trial* went
through, at the default stiffness, as a pose-only recording of that run would give). This module
imports, at its top, every module that registers methods (:mod:`lfd.eval.methods`: ``ours``,
``pose``; :mod:`lfd.eval.baselines`: ``replay``, ``manual``; :mod:`lfd.eval.ablations`: the
ablation variants), so the registry is complete wherever trials run. A method with an
``applies_to`` attribute (a set of skills) is not run on other skills: its trials are recorded as
not applicable and the summary reports ``N/A`` (the paper's Table II: manual programs exist for
insert_shaft and slide_peg only).

Seeds: trial ``i`` of a run with seed ``S`` uses ``trial_seed(S, i)``, the first 63 bits of
``np.random.SeedSequence([S, i]).generate_state(2, uint64)[0]``: independent streams per trial,
the same for every skill and method (so methods are compared on identical scenes) and
independent of the number of trials or jobs.
"""

from __future__ import annotations

import os
import time
from collections import Counter
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from lfd.eval import ablations, baselines  # noqa: F401 - they register their methods
from lfd.eval.journal import journal_path
from lfd.eval.methods import METHODS, MethodFn, applies, get_method, register
from lfd.eval.parallel import TrialError, TrialsFailed
from lfd.eval.sweeps import (
    TRIAL_COLUMNS,
    csv_text,
    error_row,
    map_journalled,
    metrics_json,
    perception_fields,
    write_atomic,
)
from lfd.sim import oracle
from lfd.sim.tasks import SKILLS, make
from lfd.sim.tasks.params import DEFAULT_PERCEPTION, DEFAULT_PLANT, perception_level, plant_level

__all__ = ["METHODS", "MethodFn", "register", "run_trials", "run_trial", "trial_seed",
           "resolve_names", "SUMMARY_COLUMNS", "trial_rows", "trials_csv_path"]

#: Columns of :func:`run_trials`' summary (the CSV of ``lfd evaluate --out``), in order.
SUMMARY_COLUMNS = ["skill", "method", "trials", "successes", "rate", "failures", "seed",
                   "perception", "perception_pos_mm", "perception_yaw_deg", "plant",
                   "wall_s_per_trial"]


def trial_seed(seed: int, i: int) -> int:
    """Seed of trial ``i`` of a run with seed ``seed`` (see the module docstring)."""
    s = np.random.SeedSequence([int(seed), int(i)]).generate_state(2, np.uint64)[0]
    return int(s >> np.uint64(1))


#: Recordings of the oracle's runs by (skill, seed), kept per process (bounded) so that
#: ``pose-oracle`` replays the very run that ``oracle`` made of the same trial.
_RECORDINGS: dict[tuple[str, int], object] = {}


def _oracle_recording(skill: str, seed: int):
    """The oracle's run of trial ``(skill, seed)``: cached, or run on a fresh scene."""
    key = (skill, int(seed))
    if key not in _RECORDINGS:
        _remember(key, oracle.run_oracle(make(skill, seed)))
    return _RECORDINGS[key]


def _remember(key, rec) -> None:
    if len(_RECORDINGS) >= 16:
        _RECORDINGS.pop(next(iter(_RECORDINGS)))
    _RECORDINGS[key] = rec


@register("oracle")
def _method_oracle(task, seed: int):
    rec = oracle.run_oracle(task)
    _remember((task.name, int(seed)), rec)
    return {"samples": len(rec.t)}


@register("pose-oracle")
def _method_pose_oracle(task, seed: int):
    rec = _oracle_recording(task.name, seed)
    oracle.replay_poses(task, rec, oracle.DEFAULT_K)
    return {"samples": len(rec.t)}


def run_trial(skill: str, method: str, seed: int, disturbance=None, *,
              perception: str = DEFAULT_PERCEPTION, plant: str = DEFAULT_PLANT) -> dict:
    """One trial: build the scene from ``seed``, run ``method``, settle, check.

    ``disturbance``: optional callable ``(task, rng) -> hook`` whose hook is installed as a
    pre-step hook of the world (see :mod:`lfd.sim.disturbances`). ``perception``: the level of
    the frames the method is given (:data:`lfd.sim.tasks.params.PERCEPTION`); ``plant``: the
    robot's deviation from the controller's model (:data:`lfd.sim.tasks.params.PLANT`). Returns a
    record
    with ``success``, ``reason``, metrics, the randomisation ``info`` (with the perception
    errors and the plant's draws), ``perception`` (the level and the trial's mean frame
    errors), ``plant`` (the level) and wall times.
    """
    fn = get_method(method)
    level = perception_level(perception).name
    plant = plant_level(plant).name
    if not applies(method, skill):
        return {"skill": skill, "method": method, "seed": seed, "success": False,
                "applicable": False, "reason": "n/a", "metrics": {}, "info": {},
                "method_out": {}, "build_s": 0.0, "run_s": 0.0,
                "perception": {"level": level}, "plant": plant}
    t0 = time.perf_counter()
    task = make(skill, seed, perception=level, plant=plant)
    if disturbance is not None:
        task.world.pre_hooks.append(disturbance(task, np.random.default_rng(seed + 1)))
    t1 = time.perf_counter()
    out = fn(task, seed) or {}
    task.run()
    ok, reason, metrics = task.check()
    t2 = time.perf_counter()
    return {"skill": skill, "method": method, "seed": seed, "success": bool(ok),
            "applicable": True, "reason": reason, "metrics": metrics, "info": dict(task.info),
            "method_out": out, "build_s": t1 - t0, "run_s": t2 - t1,
            "perception": {"level": level, **task.perception_summary()}, "plant": plant}


def _job(skill: str, methods: Sequence[str], seed: int,
         perception: str = DEFAULT_PERCEPTION, plant: str = DEFAULT_PLANT) -> list[dict]:
    return [run_trial(skill, m, seed, perception=perception, plant=plant) for m in methods]


def _job_spec(spec: dict) -> list[dict]:
    """One job of :func:`run_trials` from its spec (``skill``, ``methods``, ``trial``, ``seed``,
    ``perception``, ``plant``)."""
    return _job(spec["skill"], spec["methods"], spec["seed"],
                spec.get("perception", DEFAULT_PERCEPTION), spec.get("plant", DEFAULT_PLANT))


def _mean_perception(records: Sequence[dict], key: str) -> float:
    """Mean of a perception error ``key`` over the records that ran (NaN if none did)."""
    vals = [r["perception"][key] for r in records if key in r.get("perception", {})]
    return round(float(np.mean(vals)), 4) if vals else float("nan")


def resolve_names(skills: Sequence[str], methods: Sequence[str]) -> tuple[list[str], list[str]]:
    """Validated ``(skills, methods)`` lists: ``["all"]`` or ``[]`` means every skill; an unknown
    skill or method is a ``ValueError`` naming the known ones."""
    skills = list(SKILLS) if list(skills) in (["all"], []) else list(skills)
    methods = list(methods)
    for s in skills:
        if s not in SKILLS:
            raise ValueError(f"unknown skill {s!r}; known: {', '.join(SKILLS)}")
    for m in methods:
        get_method(m)
    return skills, methods


def run_trials(skills: Sequence[str], methods: Sequence[str], trials: int, seed: int = 0,
               out_csv: str | None = None, n_jobs: int = 1, progress: bool = True,
               scheduler=None, *, resume: bool = False,
               perception: str = DEFAULT_PERCEPTION,
               plant: str = DEFAULT_PLANT) -> tuple[list[dict], list[dict]]:
    """Run ``trials`` seeded trials of every skill x method; one summary row per (skill, method).

    Columns (:data:`SUMMARY_COLUMNS`): ``skill, method, trials, successes, rate, failures``
    ("reason:count;..."), ``seed``, ``perception`` (the level every method was given,
    :data:`lfd.sim.tasks.params.PERCEPTION`), ``perception_pos_mm`` and ``perception_yaw_deg``
    (the mean absolute registration error of the perceived frames over the cell's trials),
    ``plant`` (the robot's level, :data:`lfd.sim.tasks.params.PLANT`), ``wall_s_per_trial``;
    ``successes`` is None and ``rate`` NaN for a method that does not apply to the skill. Jobs
    (one per skill and trial, all methods on the same scene) run through
    :func:`lfd.eval.parallel.map_trials`: in this process in order when ``n_jobs == 1``
    (default), on the local cores with joblib otherwise (``-1`` = all), or on the Dask cluster
    ``scheduler`` (address, ``Client`` or cluster) when given; the records come back in job
    order, identical on every backend. A failing job does not stop the others:
    :class:`lfd.eval.parallel.TrialsFailed` is raised at the end (after the files are written),
    naming each failed job's skill, methods and seed.

    ``out_csv``: also write the summary there and the per-trial rows to ``<stem>.trials.csv``
    (:data:`lfd.eval.sweeps.TRIAL_COLUMNS`, a failed job's trials with reason ``error``), both
    atomically at the end; meanwhile every finished job is journalled to
    ``<out_csv>.partial.jsonl`` (:mod:`lfd.eval.journal`, removed after a run without errors),
    and ``resume`` continues an interrupted or failed run from it (exactly the rows of an
    uninterrupted run). Returns ``(summary rows, list of per-trial records)``.
    """
    skills, methods = resolve_names(skills, methods)
    level = perception_level(perception).name
    plant = plant_level(plant).name
    import lfd.eval.trials as this  # deferred: picklable by reference even when run as __main__

    jobs = [{"skill": s, "methods": list(methods), "trial": i, "seed": trial_seed(seed, i),
             "perception": level, "plant": plant}
            for s in skills for i in range(int(trials))]
    journal = journal_path(out_csv) if out_csv else None
    out = map_journalled(this._job_spec, jobs, journal, resume=resume, n_jobs=n_jobs,
                         scheduler=scheduler, progress=progress)
    failures = [r for r in out if isinstance(r, TrialError)]
    records: list[dict] = [r for recs in out if not isinstance(recs, TrialError) for r in recs]
    rows = []
    for s in skills:
        for m in methods:
            rs = [r for r in records if r["skill"] == s and r["method"] == m]
            if rs and not any(r.get("applicable", True) for r in rs):
                rows.append({"skill": s, "method": m, "trials": len(rs), "successes": None,
                             "rate": float("nan"), "failures": "N/A", "seed": int(seed),
                             "perception": level, "perception_pos_mm": float("nan"),
                             "perception_yaw_deg": float("nan"), "plant": plant,
                             "wall_s_per_trial": 0.0})
                continue
            fails = Counter(r["reason"] for r in rs if not r["success"])
            rows.append({
                "skill": s, "method": m, "trials": len(rs),
                "successes": sum(r["success"] for r in rs),
                "rate": sum(r["success"] for r in rs) / max(1, len(rs)),
                "failures": ";".join(f"{k}:{v}" for k, v in sorted(fails.items())),
                "seed": int(seed), "perception": level,
                "perception_pos_mm": _mean_perception(rs, "perception_pos_mm"),
                "perception_yaw_deg": _mean_perception(rs, "perception_yaw_deg"),
                "plant": plant,
                "wall_s_per_trial": round(float(np.mean([r["build_s"] + r["run_s"]
                                                         for r in rs])), 3),
            })
    if out_csv:
        per_trial = trial_rows(jobs, out, skills, methods)
        write_atomic(trials_csv_path(out_csv), csv_text(per_trial, TRIAL_COLUMNS))
        write_atomic(out_csv, csv_text(rows, SUMMARY_COLUMNS, nullable_int=["successes"]))
        if not failures:
            journal.unlink(missing_ok=True)
    if failures:
        raise TrialsFailed(out, failures)
    return rows, records


def trials_csv_path(out_csv: str | os.PathLike) -> Path:
    """The per-trial file of a summary ``out_csv``: ``f.csv`` -> ``f.trials.csv``."""
    p = Path(out_csv)
    return p.with_name(f"{p.stem}.trials{p.suffix or '.csv'}")


def trial_rows(jobs: Sequence[dict], out: Sequence, skills: Sequence[str],
               methods: Sequence[str]) -> list[dict]:
    """Per-trial rows (:data:`lfd.eval.sweeps.TRIAL_COLUMNS`) of :func:`run_trials`' jobs and
    their results (a list of records, or a :class:`~lfd.eval.parallel.TrialError` whose trials
    become rows with reason ``error``), ordered by skill, method, trial."""
    rows = []
    for job, res in zip(jobs, out, strict=True):
        for k, m in enumerate(job["methods"]):
            base = {"skill": job["skill"], "method": m, "trial": job["trial"],
                    "seed": job["seed"]}
            if isinstance(res, TrialError):
                rows.append(error_row(res, **base))
                continue
            r = res[k]
            rows.append({**base, **perception_fields(r), "plant": r.get("plant", ""),
                         "success": bool(r["success"]), "reason": r["reason"],
                         "metrics": metrics_json(r["metrics"]),
                         "applicable": bool(r.get("applicable", True)), "error": "",
                         "wall_s": round(r["build_s"] + r["run_s"], 4)})
    rows = [{c: r.get(c) for c in TRIAL_COLUMNS} for r in rows]
    order = {(s, m): i for i, (s, m) in enumerate((s, m) for s in skills for m in methods)}
    return sorted(rows, key=lambda r: (order[(r["skill"], r["method"])], r["trial"]))
