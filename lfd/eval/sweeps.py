"""Sweeps that keep their results: per-trial CSV, a JSON record of how to rerun, Wilson intervals.

:func:`run_sweep` runs ``trials`` seeded trials of every skill x method (trial ``i`` of base seed
``S`` uses ``lfd.eval.trials.trial_seed(S, i)``, the same scene for every method) through
:func:`lfd.eval.parallel.map_trials` (in-process, local cores, or a Dask cluster: identical rows)
and writes two files into ``data/results/`` (:data:`DEFAULT_DIR`, relative to the working
directory like ``data/demos``):

``<name>.csv``
    one row per trial: ``skill, method, trial, seed, success, reason, metrics`` (the check's
    metrics as JSON), plus ``applicable`` (False for a method that does not apply to the skill,
    reason ``n/a``), ``error`` (empty, or ``Type: message`` if the trial raised; reason
    ``error``) and ``wall_s`` (build + run time of the trial).
``<name>.json``
    ``name``, ``summary`` (:func:`summarize` as a list of rows), ``seed`` (the base seed),
    ``skills``, ``methods``, ``trials``, ``versions`` (lfd, mujoco, numpy, python),
    ``command`` (the command line that reruns the sweep: ``python -m lfd.eval.sweeps ...``),
    ``wall_s`` (wall time of the sweep), ``backend``, ``errors`` and ``created`` (UTC).

:func:`summarize` turns per-trial rows into successes/trials per (skill, method) with a 95 %
Wilson score interval (:func:`wilson_interval`); :func:`load_sweep` reads a sweep back.
"""

from __future__ import annotations

import argparse
import json
import math
import platform
import shlex
import sys
import time
from collections import Counter
from collections.abc import Sequence
from datetime import UTC, datetime
from pathlib import Path
from statistics import NormalDist

__all__ = ["DEFAULT_DIR", "wilson_interval", "summarize", "run_sweep", "load_sweep",
           "trial_frame",
           "sweep_trial", "sweep_command", "sweep_main"]

#: Where :func:`run_sweep` writes ``<name>.csv`` and ``<name>.json`` by default.
DEFAULT_DIR = Path("data/results")

#: Columns of the per-trial CSV, in order.
TRIAL_COLUMNS = ["skill", "method", "trial", "seed", "success", "reason", "metrics",
                 "applicable", "error", "wall_s"]


def wilson_interval(successes: int, trials: int, confidence: float = 0.95) -> tuple[float, float]:
    """Wilson score interval of a binomial proportion ``successes / trials``.

    With ``p = k/n`` and ``z`` the two-sided normal quantile of ``confidence``:
    ``(p + z^2/2n +- z sqrt(p(1-p)/n + z^2/4n^2)) / (1 + z^2/n)``. Unlike the normal
    approximation it stays inside [0, 1] and is not degenerate at 0/n or n/n
    (e.g. 9/10 -> [0.596, 0.982], 0/10 -> [0, 0.278]). ``(nan, nan)`` for ``trials == 0``.
    """
    k, n = int(successes), int(trials)
    if not 0 <= k <= n:
        raise ValueError(f"need 0 <= successes <= trials, got {k}/{n}")
    if n == 0:
        return float("nan"), float("nan")
    z = NormalDist().inv_cdf(0.5 + confidence / 2.0)
    p = k / n
    denom = 1.0 + z * z / n
    centre = (p + z * z / (2 * n)) / denom
    half = z * math.sqrt(p * (1.0 - p) / n + z * z / (4 * n * n)) / denom
    # at k = 0 (k = n) the lower (upper) end is exactly 0 (1) but for rounding
    lo = 0.0 if k == 0 else max(0.0, centre - half)
    hi = 1.0 if k == n else min(1.0, centre + half)
    return lo, hi


def summarize(df, confidence: float = 0.95):
    """Successes/trials per (skill, method) of per-trial rows, with Wilson intervals.

    ``df``: a DataFrame with at least ``skill, method, success`` (and optionally ``reason``,
    ``applicable``, ``error``), e.g. a sweep's CSV. Returns one row per (skill, method), in
    order of first appearance, with ``trials`` (trials that ran to a verdict), ``successes``,
    ``rate``, ``ci_low``, ``ci_high``, ``failures`` (``reason:count;...`` of unsuccessful
    trials) and ``errors`` (trials that raised; not counted in ``trials``). A method that
    does not apply to a skill gets ``successes`` <NA>, NaN rate and interval and failures
    ``N/A``.
    """
    import pandas as pd

    rows = []
    for (skill, method), g in df.groupby(["skill", "method"], sort=False):
        applicable = g["applicable"].astype(bool) if "applicable" in g else pd.Series(True, g.index)
        if "error" in g:
            errored = g["error"].fillna("").astype(str).str.len() > 0
        else:
            errored = pd.Series(False, g.index)
        ran = g[applicable & ~errored]
        n_err = int(errored.sum())
        if not applicable.any():
            rows.append({"skill": skill, "method": method, "trials": len(g), "successes": None,
                         "rate": float("nan"), "ci_low": float("nan"), "ci_high": float("nan"),
                         "failures": "N/A", "errors": n_err})
            continue
        ok = ran["success"].astype(bool)
        k, n = int(ok.sum()), len(ran)
        lo, hi = wilson_interval(k, n, confidence)
        reasons = ran.loc[~ok, "reason"] if "reason" in ran else pd.Series("failed", ran.index[~ok])
        fails = Counter(str(r) for r in reasons)
        rows.append({"skill": skill, "method": method, "trials": n, "successes": k,
                     "rate": k / n if n else float("nan"), "ci_low": lo, "ci_high": hi,
                     "failures": ";".join(f"{r}:{c}" for r, c in sorted(fails.items())),
                     "errors": n_err})
    out = pd.DataFrame(rows, columns=["skill", "method", "trials", "successes", "rate",
                                      "ci_low", "ci_high", "failures", "errors"])
    out["successes"] = out["successes"].astype("Int64")
    return out


def sweep_trial(spec: dict) -> dict:
    """One trial of a sweep from its spec (``skill``, ``method``, ``trial``, ``seed``): runs
    :func:`lfd.eval.trials.run_trial` and returns the CSV row (metrics as JSON text)."""
    from lfd.eval.trials import run_trial

    r = run_trial(spec["skill"], spec["method"], spec["seed"])
    return {"skill": spec["skill"], "method": spec["method"], "trial": spec["trial"],
            "seed": spec["seed"], "success": bool(r["success"]), "reason": r["reason"],
            "metrics": json.dumps(r["metrics"], sort_keys=True, default=_json_default),
            "applicable": bool(r.get("applicable", True)), "error": "",
            "wall_s": round(r["build_s"] + r["run_s"], 4)}


def _json_default(x):
    """JSON for numpy scalars/arrays (``.tolist()``/``.item()``) and anything else as text."""
    if hasattr(x, "tolist"):
        return x.tolist()
    return str(x)


def _versions() -> dict:
    import mujoco
    import numpy

    import lfd

    return {"lfd": lfd.__version__, "mujoco": mujoco.__version__, "numpy": numpy.__version__,
            "python": platform.python_version()}


def _command(name, skills, methods, trials, seed, results_dir) -> str:
    args = ["python", "-m", "lfd.eval.sweeps", "--name", name, "--skills", ",".join(skills),
            "--methods", ",".join(methods), "--trials", str(trials), "--seed", str(seed)]
    if Path(results_dir) != DEFAULT_DIR:
        args += ["--dir", str(results_dir)]
    return shlex.join(args)


def sweep_command(name: str, skills: Sequence[str], methods: Sequence[str], trials: int,
                  seed: int = 0, results_dir: str | Path | None = None) -> str:
    """The command line (run from the repository root) that :func:`run_sweep` records for these
    arguments: ``python -m lfd.eval.sweeps --name NAME --skills ... --methods ... --trials N --seed
    S`` (plus ``--dir DIR`` unless it is :data:`DEFAULT_DIR`)."""
    return _command(name, list(skills), list(methods), int(trials), int(seed),
                    DEFAULT_DIR if results_dir is None else results_dir)


def _nan_to_none(x):
    if isinstance(x, float) and math.isnan(x):
        return None
    if x is not None and type(x).__name__ == "NAType":
        return None
    return x.item() if hasattr(x, "item") else x


def trial_frame(out: Sequence, cells: Sequence[tuple[str, str]]):
    """Per-trial DataFrame (:data:`TRIAL_COLUMNS`) of the records ``out`` of
    :func:`lfd.eval.parallel.map_trials` (``on_error="return"``): a
    :class:`~lfd.eval.parallel.TrialError` becomes a failed row with reason ``error`` and the error
    text; rows in the order of ``cells`` ((skill, method) pairs), then trial, whatever order the
    jobs were laid out in."""
    import pandas as pd

    from lfd.eval.parallel import TrialError

    rows = [r if not isinstance(r, TrialError) else
            {**r.spec, "success": False, "reason": "error", "metrics": "{}", "applicable": True,
             "error": f"{r.exc_type}: {r.message}", "wall_s": float("nan")} for r in out]
    df = pd.DataFrame(rows, columns=TRIAL_COLUMNS)
    order = {c: k for k, c in enumerate(cells)}
    return (df.assign(_k=[order[(s, m)] for s, m in zip(df["skill"], df["method"], strict=True)])
              .sort_values(["_k", "trial"], kind="stable").drop(columns="_k")
              .reset_index(drop=True))


def run_sweep(name: str, skills: Sequence[str], methods: Sequence[str], trials: int,
              seed: int = 0, *, n_jobs: int = -1, scheduler=None, progress: bool = True,
              results_dir: str | Path | None = None, on_error: str = "raise"):
    """Run a sweep of seeded trials and keep its results (see the module docstring).

    Parameters
    ----------
    name
        File stem: writes ``<results_dir>/<name>.csv`` and ``<name>.json``.
    skills, methods
        Skills (``["all"]`` for all of :data:`lfd.sim.tasks.SKILLS`) and registered methods.
    trials, seed
        Trials per (skill, method) and the base seed.
    n_jobs, scheduler, progress
        Backend of :func:`lfd.eval.parallel.map_trials` (default: all local cores). Rows are the
        same on every backend.
    results_dir
        Directory of the files (default :data:`DEFAULT_DIR`); created if needed.
    on_error
        A trial that raises is written as a row with reason ``error`` and its message in
        ``error`` (and counted in the summary's ``errors``, not in ``trials``), and the files
        are written in any case; then ``"raise"`` (default) raises
        :class:`lfd.eval.parallel.TrialsFailed` naming each failed trial, ``"keep"`` returns.

    Returns
    -------
    (summary, trials_df)
        :func:`summarize` of the per-trial DataFrame, and that DataFrame.
    """

    from lfd.eval.trials import resolve_names, trial_seed
    from lfd.eval.parallel import TrialError, TrialsFailed, map_trials

    if on_error not in ("raise", "keep"):
        raise ValueError(f"on_error must be 'raise' or 'keep', not {on_error!r}")
    skills, methods = resolve_names(skills, methods)
    results_dir = DEFAULT_DIR if results_dir is None else Path(results_dir)
    specs = [{"skill": s, "method": m, "trial": i, "seed": trial_seed(seed, i)}
             for s in skills for i in range(int(trials)) for m in methods]
    import lfd.eval.sweeps as _self  # picklable by reference even when run as __main__

    t0 = time.perf_counter()
    out = map_trials(_self.sweep_trial, specs, n_jobs=n_jobs, scheduler=scheduler,
                     progress=progress, desc=name, on_error="return")
    wall = time.perf_counter() - t0
    failures = [r for r in out if isinstance(r, TrialError)]
    df = trial_frame(out, [(s, m) for s in skills for m in methods])
    summary = summarize(df)
    backend = (f"dask:{getattr(scheduler, 'scheduler_address', scheduler)}"
               if scheduler is not None else f"joblib:n_jobs={n_jobs}" if n_jobs != 1
               else "in-process")
    meta = {
        "name": name,
        "summary": [{k: _nan_to_none(v) for k, v in row.items()}
                    for row in summary.to_dict(orient="records")],
        "seed": int(seed), "skills": skills, "methods": methods, "trials": int(trials),
        "versions": _versions(),
        "command": _command(name, skills, methods, trials, seed, results_dir),
        "wall_s": round(wall, 3), "backend": backend, "errors": len(failures),
        "created": datetime.now(UTC).isoformat(timespec="seconds"),
    }
    results_dir.mkdir(parents=True, exist_ok=True)
    csv_path, json_path = results_dir / f"{name}.csv", results_dir / f"{name}.json"
    _write_atomic(csv_path, df.to_csv(index=False))
    _write_atomic(json_path, json.dumps(meta, indent=2) + "\n")
    if failures and on_error == "raise":
        raise TrialsFailed(out, failures)
    return summary, df


def _write_atomic(path: Path, text: str) -> None:
    """Write ``text`` to ``path`` through a temporary file, so a crash never leaves half a file."""
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(text)
    tmp.replace(path)


def load_sweep(name: str, results_dir: str | Path | None = None):
    """Read a sweep written by :func:`run_sweep`: ``(trials DataFrame, metadata dict)``; the
    ``metrics`` column is parsed back from JSON."""
    import pandas as pd

    d = DEFAULT_DIR if results_dir is None else Path(results_dir)
    df = pd.read_csv(d / f"{name}.csv", keep_default_na=False,
                     dtype={"skill": str, "method": str, "reason": str, "error": str})
    df["metrics"] = [json.loads(m) if m else {} for m in df["metrics"]]
    df["wall_s"] = pd.to_numeric(df["wall_s"], errors="coerce")
    for c in ("success", "applicable"):
        df[c] = df[c].map(lambda v: v if isinstance(v, bool) else str(v) == "True")
    meta = json.loads((d / f"{name}.json").read_text())
    return df, meta


def sweep_main(argv: Sequence[str] | None = None) -> int:
    """CLI: ``python -m lfd.eval.sweeps --name NAME --skills LIST|all --methods LIST --trials N
    --seed S [--dir DIR] [--jobs J] [--scheduler ADDRESS] [--quiet]``: runs :func:`run_sweep`
    and prints the summary with its Wilson intervals; exit status 1 if a trial raised."""
    from lfd.eval.parallel import TrialsFailed

    ap = argparse.ArgumentParser(prog="python -m lfd.eval.sweeps",
                                 description=__doc__.splitlines()[0])
    ap.add_argument("--name", required=True, help="file stem of data/results/<name>.csv|json")
    ap.add_argument("--skills", default="all", help="comma-separated skills, or 'all'")
    ap.add_argument("--methods", default="oracle,pose-oracle", help="comma-separated methods")
    ap.add_argument("--trials", type=int, default=10)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--dir", default=None, help=f"results directory (default {DEFAULT_DIR})")
    ap.add_argument("--jobs", type=int, default=-1,
                    help="local worker processes (default -1: all cores; 1: in this process)")
    ap.add_argument("--scheduler", default=None,
                    help="Dask scheduler address (e.g. tcp://host:8786); overrides --jobs")
    ap.add_argument("--quiet", action="store_true", help="no progress bar")
    a = ap.parse_args(argv)
    try:
        summary, _ = run_sweep(a.name, [s for s in a.skills.split(",") if s],
                               [m for m in a.methods.split(",") if m], a.trials, a.seed,
                               n_jobs=a.jobs, scheduler=a.scheduler, progress=not a.quiet,
                               results_dir=a.dir)
    except TrialsFailed as e:
        print(e, file=sys.stderr)
        return 1
    with __import__("pandas").option_context("display.width", 200, "display.max_columns", 20):
        print(summary.to_string(index=False))
    return 0


if __name__ == "__main__":  # pragma: no cover
    raise SystemExit(sweep_main())
