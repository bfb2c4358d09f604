"""``lfd sweep KIND ...``: the sweeps that keep their results under ``data/results`` (the book
reads them), and ``lfd assembly``: the seven skills chained in one scene.

============  =========================================================================
``trials``    skills x methods (:func:`lfd.eval.sweeps.run_sweep`): the 100-trial Table II
``new-poses`` skills x methods x fixture offsets (:func:`lfd.eval.new_poses.run_new_poses`)
``ablations`` method variants, N and M curves (:func:`lfd.eval.ablations.run_ablations`)
============  =========================================================================

Every argument is checked before any trial (:mod:`lfd.cli.checks`). A run is either reported,
on a base seed drawn afresh after the defaults were frozen (``--seed S --seed-drawn
YYYY-MM-DD``; a tuning seed, :data:`lfd.provenance.TUNING_SEEDS`, is refused), or a tuning run
(``--tuning``, labelled so in its record); one of the two is required, and the record's
``provenance`` block (:func:`lfd.provenance.stamp`) says which. Each finished trial is
journalled (``<name>.csv.partial.jsonl`` beside the results) as it completes, so an interrupted
or failed sweep loses nothing; ``--resume`` continues it with the same arguments and writes
exactly the files of an uninterrupted run. A sweep whose trials raised writes its files all the
same (those trials as rows with reason ``error``) and exits with status 1.
"""

from __future__ import annotations

import sys
from collections.abc import Sequence
from pathlib import Path

import imageio.v3 as iio

from lfd.cli import ArgumentParser, CliError, checks
from lfd.eval import ablations, assembly, new_poses, sweeps
from lfd.eval.methods import METHODS
from lfd.eval.trials import resolve_names
from lfd.sim.tasks import SKILLS

__all__ = ["sweep_main", "assembly_main", "KINDS"]

#: Sweep kinds -> one-line help.
KINDS = {
    "trials": "seeded trials of skills x methods (the 100-trial Table II)",
    "new-poses": "success against fixture shifts and yaws (new part poses)",
    "ablations": "the method's variants and its N and M curves",
}


def _names(text: str) -> list[str]:
    return [v for v in text.split(",") if v]


def _numbers(text: str, option: str, kind=float) -> list:
    try:
        return [kind(v) for v in text.split(",") if v.strip()]
    except ValueError:
        raise CliError(f"{option}: expected comma-separated numbers, got {text!r}") from None


def _seed_options(p: ArgumentParser) -> None:
    p.add_argument("--seed-drawn", default=None, metavar="YYYY-MM-DD",
                   help="date the base seed was drawn (required for a reported run)")
    p.add_argument("--tuning", action="store_true",
                   help="a tuning run (a tuning seed allowed; the record says so)")


def _common(p: ArgumentParser, jobs_default: int = -1) -> None:
    _seed_options(p)
    p.add_argument("--dir", default=None, help="results directory (default data/results)")
    p.add_argument("--resume", action="store_true",
                   help="continue an interrupted sweep with the same arguments")
    p.add_argument("--jobs", type=int, default=jobs_default,
                   help=f"local worker processes (default {jobs_default}; -1: all usable cores)")
    p.add_argument("--force-jobs", action="store_true",
                   help="allow more --jobs than usable cores")
    p.add_argument("--scheduler", default=None,
                   help="Dask scheduler address (e.g. tcp://host:8786); overrides --jobs")
    p.add_argument("--quiet", action="store_true", help="no progress bar")


def _parser() -> ArgumentParser:
    ap = ArgumentParser(prog="lfd sweep", description="Sweeps that keep their results.")
    sub = ap.add_subparsers(dest="kind", required=True, metavar="KIND",
                            parser_class=ArgumentParser)
    p = sub.add_parser("trials", help=KINDS["trials"])
    p.add_argument("--name", required=True, help="file stem of <dir>/<name>.csv|json")
    p.add_argument("--skills", default="all", help="comma-separated skills, or 'all'")
    p.add_argument("--methods", required=True, help="comma-separated methods")
    p.add_argument("--trials", type=int, default=10, help="trials per cell (default 10)")
    p.add_argument("--seed", type=int, default=0, help="base seed (default 0)")
    checks.add_perception(p)
    checks.add_plant(p)
    _common(p)
    p = sub.add_parser("new-poses", help=KINDS["new-poses"])
    p.add_argument("--name", default=new_poses.NAME, help=f"file stem (default {new_poses.NAME})")
    p.add_argument("--trials", type=int, default=5, help="trials per (skill, method, offset)")
    p.add_argument("--seed", type=int, default=0, help="base seed (default 0)")
    p.add_argument("--skills", default=",".join(new_poses.SKILLS))
    p.add_argument("--methods", default=",".join(new_poses.METHODS))
    p.add_argument("--shifts-cm", default=",".join(f"{100 * s:g}" for s in new_poses.SHIFTS_M),
                   help="shift levels [cm] along --direction-deg")
    p.add_argument("--yaws-deg", default=",".join(f"{y:g}" for y in new_poses.YAWS_DEG),
                   help="yaw levels [deg] about the fixture's axis")
    p.add_argument("--direction-deg", type=float, default=new_poses.DIRECTION_DEG,
                   help="shift direction in the table plane [deg from world x]")
    _common(p)
    p = sub.add_parser("ablations", help=KINDS["ablations"])
    p.add_argument("--name", default="ablations", help="file stem (default ablations)")
    p.add_argument("--trials", type=int, default=20, help="trials per cell (default 20)")
    p.add_argument("--seed", type=int, default=0, help="base seed (default 0)")
    p.add_argument("--skills", default=",".join(ablations.SWEEP_SKILLS),
                   help="skills of the method variants")
    p.add_argument("--curve-skills", default=",".join(ablations.CURVE_SKILLS),
                   help="skills of the N and M curves")
    p.add_argument("--variants", default=",".join(n for n in ablations.ABLATIONS
                                                  if n != ablations.REFERENCE),
                   help="fixed variants (default: all of lfd.eval.ablations.ABLATIONS)")
    p.add_argument("--n-grid", default=",".join(map(str, ablations.N_GRID)), help="values of N")
    p.add_argument("--m-grid", default=",".join(map(str, ablations.M_GRID)), help="values of M")
    p.add_argument("--learn-repeats", type=int, default=2,
                   help="fresh fits per cell for the learning times (default 2)")
    p.add_argument("--list", action="store_true", help="print the cells and exit")
    _common(p, jobs_default=1)
    return ap


def _backend(a) -> dict:
    """The checked backend options (before any work)."""
    if a.scheduler is not None:
        checks.scheduler_reachable(a.scheduler)
    else:
        checks.jobs(a.jobs, a.force_jobs)
    results = Path(a.dir) if a.dir else sweeps.DEFAULT_DIR
    if results.exists() and not results.is_dir():
        raise CliError(f"--dir {results} is not a directory")
    return {"n_jobs": a.jobs, "scheduler": a.scheduler, "progress": not a.quiet,
            "journal": True, "resume": a.resume}


def _run(a) -> list[dict]:
    checks.count(a.trials, "--trials")
    checks.seed(a.seed)
    listing = a.kind == "ablations" and a.list  # prints the cells, runs nothing
    drawn = None if listing else checks.reported_seed(a.seed, a.seed_drawn, a.tuning)
    if a.kind == "trials":
        skills = checks.unique_names(_names(a.skills), "--skills")
        methods = checks.unique_names(_names(a.methods), "--methods")
        skills, methods = resolve_names(skills, methods)
        backend = _backend(a)
        summary, _ = sweeps.run_sweep(a.name, skills, methods, a.trials, a.seed,
                                      results_dir=a.dir, seed_drawn=drawn,
                                      perception=a.perception, plant=a.plant, **backend)
        return summary
    if a.kind == "new-poses":
        skills = checks.unique_names(_names(a.skills), "--skills")
        methods = checks.unique_names(_names(a.methods), "--methods")
        bad = [s for s in skills if s not in new_poses.SKILLS]
        if bad:
            raise CliError(f"--skills: {bad[0]!r} has no movable fixture; skills: "
                           f"{', '.join(new_poses.SKILLS)}")
        bad = [m for m in methods if m not in METHODS]
        if bad:
            raise CliError(f"--methods: unknown method {bad[0]!r}")
        shifts = [s / 100.0 for s in _numbers(a.shifts_cm, "--shifts-cm")]
        yaws = _numbers(a.yaws_deg, "--yaws-deg")
        backend = _backend(a)
        summary, _ = new_poses.run_new_poses(
            a.trials, a.seed, skills=skills, methods=methods, shifts_m=shifts, yaws_deg=yaws,
            direction_deg=a.direction_deg, out_dir=a.dir, name=a.name, on_error="raise",
            seed_drawn=drawn, **backend)
        return summary
    skills = checks.unique_names(_names(a.skills), "--skills")
    curve_skills = _names(a.curve_skills)  # may be empty: no N and M curves
    variants = checks.unique_names(_names(a.variants), "--variants")
    n_grid = _numbers(a.n_grid, "--n-grid", int)
    m_grid = _numbers(a.m_grid, "--m-grid", int)
    for s in dict.fromkeys([*skills, *curve_skills]):
        if s not in SKILLS:
            raise CliError(f"unknown skill {s!r}; known: {', '.join(SKILLS)}")
    if a.list:
        for s, m in ablations.sweep_cells(skills, curve_skills, n_grid, m_grid, variants):
            print(f"{s:<14} {m:<16} {ablations.ablation(m).description}")
        return []
    checks.count(a.learn_repeats, "--learn-repeats", 1, 100)
    backend = _backend(a)
    summary, _, _ = ablations.run_ablations(
        a.trials, a.seed, name=a.name, skills=skills, curve_skills=curve_skills, n_grid=n_grid,
        m_grid=m_grid, variants=variants, results_dir=a.dir, learn_repeats=a.learn_repeats,
        on_error="raise", seed_drawn=drawn, **backend)
    return summary


def sweep_main(argv: Sequence[str] | None = None) -> int:
    """``lfd sweep KIND ...``: see the module docstring; returns the exit status."""
    a = _parser().parse_args(argv)
    summary = _run(a)  # TrialsFailed (files written, failed trials as rows) -> exit status 1
    if summary:
        print(sweeps.format_table(summary))
    return 0


def _assembly_parser() -> ArgumentParser:
    ap = ArgumentParser(prog="lfd assembly",
                        description="The whole assembly in one scene: the seven skills chained, "
                                    "each by the learned method.")
    ap.add_argument("--seed", type=int, default=0)
    _seed_options(ap)
    ap.add_argument("--out", default=None, help="MP4 file of the chain (default: no video)")
    ap.add_argument("--json", default=None, help="write the per-skill outcomes here")
    ap.add_argument("--stills", default=None, help="directory for a PNG close-up per skill")
    ap.add_argument("--grasp", choices=("weld", "friction"), default="weld")
    ap.add_argument("--method", choices=("ours", "pose"), default="ours")
    ap.add_argument("--no-compensate", action="store_true",
                    help="do not correct the task frames for the part's offset in the hand")
    ap.add_argument("--fps", type=float, default=15.0)
    ap.add_argument("--size", default="400x300", help="size of each of the two views, WxH")
    return ap


def assembly_main(argv: Sequence[str] | None = None) -> int:
    """``lfd assembly``: one chained run; prints the per-skill outcomes."""
    argv = list(sys.argv[1:] if argv is None else argv)
    a = _assembly_parser().parse_args(argv)
    checks.seed(a.seed)
    drawn = checks.reported_seed(a.seed, a.seed_drawn, a.tuning)
    try:
        w, h = (int(v) for v in a.size.lower().split("x"))
    except ValueError:
        raise CliError(f"--size must be WxH, got {a.size!r}") from None
    if not (a.fps > 0 and w > 0 and h > 0):
        raise CliError("--fps and --size must be positive")
    checks.video_file(a.out, "--out")
    checks.output_file(a.json, "--json")
    if a.stills is not None:
        try:
            Path(a.stills).mkdir(parents=True, exist_ok=True)
        except OSError as e:
            raise CliError(f"--stills {a.stills}: {e.strerror or e}") from None
    if a.out or a.stills:
        checks.rendering_available()
    res = assembly.run_assembly(a.seed, video=a.out, fps=a.fps, width=w, height=h,
                                grasp=a.grasp, method=a.method, stills=a.stills is not None,
                                compensate_grasp=not a.no_compensate, progress=True,
                                seed_drawn=drawn)
    res.command = " ".join(["lfd assembly", *argv])
    if a.stills:
        for s, img in res.stills.items():
            iio.imwrite(Path(a.stills) / f"{s}.png", img)
    if a.json:
        res.save_json(a.json)
    print(sweeps.format_table(res.rows()))
    print(f"{res.n_success}/7 skills succeeded; sim {res.sim_time:.1f} s, wall {res.wall_s:.1f} s"
          + (f"; video {res.video} ({res.video_frames} frames)" if res.video else ""))
    return 0
