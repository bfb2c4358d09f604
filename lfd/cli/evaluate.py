"""``lfd evaluate``: seeded trials of skills x methods (:func:`lfd.eval.trials.run_trials`).

Every argument is checked before the first trial (:mod:`lfd.cli.checks`). With ``--out F`` the
summary goes to ``F`` and the per-trial rows to ``F``'s ``.trials.csv``, both written atomically
at the end; meanwhile each finished trial is journalled (``F.partial.jsonl``), so that Ctrl-C, a
crash or a failing trial loses nothing, and ``--resume`` continues the run with the same
arguments, giving exactly the rows of an uninterrupted run. Exit status 1 if a trial raised (its
rows say which, with the error), 130 if interrupted.
"""

from __future__ import annotations

from collections.abc import Sequence

from lfd.cli import ArgumentParser, CliError, checks
from lfd.eval.sweeps import format_table
from lfd.eval.trials import SUMMARY_COLUMNS, resolve_names, run_trials, trials_csv_path

__all__ = ["evaluate_main"]


def _parser() -> ArgumentParser:
    ap = ArgumentParser(prog="lfd evaluate",
                        description="Seeded success-rate trials of skills x methods.")
    ap.add_argument("--skills", default="all", help="comma-separated skills, or 'all'")
    ap.add_argument("--methods", default="oracle,pose-oracle", help="comma-separated methods")
    ap.add_argument("--trials", type=int, default=10, help="trials per skill (default 10)")
    ap.add_argument("--seed", type=int, default=0, help="base seed (default 0)")
    ap.add_argument("--out", default=None,
                    help="CSV file of the summary (per-trial rows beside it, .trials.csv)")
    ap.add_argument("--resume", action="store_true",
                    help="continue an interrupted run with the same arguments and --out")
    ap.add_argument("--jobs", type=int, default=-1,
                    help="local worker processes (default -1: all usable cores; 1: in this "
                         "process)")
    ap.add_argument("--force-jobs", action="store_true",
                    help="allow more --jobs than usable cores")
    ap.add_argument("--scheduler", default=None,
                    help="Dask scheduler address (e.g. tcp://host:8786); overrides --jobs")
    ap.add_argument("--quiet", action="store_true", help="no progress bar")
    checks.add_perception(ap)
    checks.add_plant(ap)
    return ap


def evaluate_main(argv: Sequence[str] | None = None) -> int:
    """``lfd evaluate``: see the module docstring; returns the exit status."""
    a = _parser().parse_args(argv)
    skills = checks.unique_names([s for s in a.skills.split(",") if s], "--skills")
    methods = checks.unique_names([m for m in a.methods.split(",") if m], "--methods")
    try:
        skills, methods = resolve_names(skills, methods)
    except ValueError as e:
        raise CliError(f"{'--skills' if 'skill' in str(e) else '--methods'}: {e}") from None
    checks.count(a.trials, "--trials")
    checks.seed(a.seed)
    out = checks.output_file(a.out, "--out")
    if out is not None:
        checks.output_file(trials_csv_path(out), "--out")
    if a.resume and out is None:
        raise CliError("--resume needs the --out of the interrupted run")
    if a.scheduler is not None:
        checks.scheduler_reachable(a.scheduler)
    else:
        checks.jobs(a.jobs, a.force_jobs)
    rows, _ = run_trials(skills, methods, a.trials, a.seed, None if out is None else str(out),
                         a.jobs, progress=not a.quiet, scheduler=a.scheduler, resume=a.resume,
                         perception=a.perception, plant=a.plant)
    print(format_table(rows, SUMMARY_COLUMNS))
    return 0
