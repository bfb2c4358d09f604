"""``lfd demos`` (record demonstrations with the simulated teacher) and ``lfd verify`` (check a
dataset), on :mod:`lfd.sim.datasets`.

``lfd demos`` writes where it is told: ``--out``, else the dataset root of
:func:`lfd.paths.demo_root` (``$LFD_DEMO_ROOT``, else ``data/demos``). A directory that already
holds demonstrations (the shipped dataset among them) is refused before any simulation unless
``--force``; even then it replaces only files that an earlier ``lfd demos`` wrote (listed in the
manifest) and never deletes any other file.
"""

from __future__ import annotations

from pathlib import Path

from lfd.cli import ArgumentParser, checks
from lfd.paths import demo_root
from lfd.sim.datasets import TABLE_I_M, generate_demos, verify_dataset

__all__ = ["demos_main", "verify_main"]


def _demos_parser() -> ArgumentParser:
    p = ArgumentParser(
        prog="lfd demos",
        description="Record demonstrations from the simulated kinesthetic teacher (only those "
        "that pass the task's physical check are kept) and update the manifest.",
    )
    p.add_argument("skill", help=f"one of {', '.join(TABLE_I_M)}, or 'all'")
    p.add_argument("--n", type=int, default=None,
                   help="demonstrations to keep (default: the paper's M of Table I)")
    p.add_argument("--seed", type=int, default=0, help="dataset seed (default 0)")
    p.add_argument("--out", type=Path, default=None,
                   help="output directory: the skill's directory (default "
                   "$LFD_DEMO_ROOT/<skill> or data/demos/<skill>); with 'all', the root holding "
                   "one directory per skill. The manifest is written to the parent of the skill "
                   "directories.")
    p.add_argument("--force", action="store_true",
                   help="replace the demonstrations an earlier run wrote there")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    checks.add_perception(p)
    return p


def demos_main(argv: list[str] | None = None) -> int:
    """``lfd demos SKILL|all [--n M] [--seed S] [--out DIR] [--force] [--quiet]
    [--perception LEVEL]`` (the level of the frames recorded with the demonstrations)."""
    args = _demos_parser().parse_args(argv)
    if args.n is not None and args.n < 1:
        raise ValueError(f"--n must be >= 1, got {args.n}")
    if args.seed < 0:
        raise ValueError(f"--seed must be >= 0, got {args.seed}")
    if args.skill == "all":
        skills = list(TABLE_I_M)
        root = demo_root() if args.out is None else args.out
        outs = {s: root / s for s in skills}
    elif args.skill in TABLE_I_M:
        skills = [args.skill]
        outs = {args.skill: demo_root() / args.skill if args.out is None else args.out}
    else:
        raise ValueError(f"unknown skill {args.skill!r}; known: {', '.join(TABLE_I_M)}, all")
    for s in skills:
        demos, entry = generate_demos(s, args.n, args.seed, outs[s], progress=not args.quiet,
                                      overwrite=args.force, perception=args.perception)
        steps = [d.T for d in demos]
        print(f"{s}: kept {entry['kept']}, discarded {entry['discarded']}, steps {steps} "
              f"-> {outs[s]}")
    return 0


def verify_main(argv: list[str] | None = None) -> int:
    """``lfd verify DIR``: every problem of the dataset on its own line; status 1 if any."""
    p = ArgumentParser(
        prog="lfd verify",
        description="Check a dataset: every file loads, is of its directory's skill and is "
        "plausible (SI units), and matches the manifest when there is one.")
    p.add_argument("dir", type=Path, help="a dataset root (one directory per skill) or one "
                   "skill's directory")
    args = p.parse_args(argv)
    problems = verify_dataset(args.dir)
    for line in problems:
        print(line)
    print(f"{args.dir}: {'ok' if not problems else f'{len(problems)} problem(s)'}")
    return 1 if problems else 0
