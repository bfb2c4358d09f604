"""Where a result came from: the code and the demonstrations it was computed from, the commit,
the package versions and the base seed.

Every stored result (a sweep's JSON record, the assembly chain's record) carries one block,
``"provenance"``, made in one place, :func:`stamp`:

``commit``, ``dirty``
    :func:`git_commit` (``HEAD``) and :func:`git_dirty` (uncommitted changes to the paths that
    :func:`results_hash` covers; ``None`` outside a git checkout).
``results_hash``, ``code_hash``, ``demos_hash``
    :func:`results_hash` and its two parts (:func:`code_hash`, :func:`demos_hash`): a page or a
    test recomputes it and says "stale" when it differs, whether the code or the
    demonstrations changed. The commit alone cannot tell: a result may be computed from an
    uncommitted tree, and a commit that touches only the book changes no number.
``versions``
    :func:`versions` (package versions are recorded, not hashed: ``environment.lock`` pins them,
    and a hash that changed with Python's patch release would call every result stale).
``created``
    UTC time of the stamp (ISO 8601, seconds).
``seed``, ``seed_drawn``, ``tuning``
    the base seed and the date (``YYYY-MM-DD``) it was drawn. A result is *reported* only with
    ``seed_drawn``, which a tuning seed (:data:`TUNING_SEEDS`) cannot have; without it the result
    is labelled ``tuning: true``: computed on a seed that was looked at while tuning, or on one
    whose drawing nobody recorded.

Also here: :func:`versions`, :func:`git_commit`, used by other files that record their origin
(the demonstration manifest).
"""

from __future__ import annotations

import hashlib
import importlib.metadata as metadata
import platform
import subprocess
from collections.abc import Mapping
from datetime import UTC, date, datetime
from pathlib import Path

import lfd
from lfd.paths import demo_root

__all__ = ["DISTRIBUTIONS", "TUNING_SEEDS", "RESULT_TREES", "NOT_RESULTS", "versions",
           "git_commit", "git_dirty", "result_sources", "code_hash", "demos_hash",
           "results_hash", "check_seed_drawn", "stamp"]

#: Distribution names whose versions :func:`versions` records, after ``lfd``, in this order
#: (``pin`` is Pinocchio's distribution).
DISTRIBUTIONS: tuple[str, ...] = ("mujoco", "numpy", "scipy", "pin")

#: The directory of the ``lfd`` package.
PACKAGE_DIR = Path(lfd.__file__).resolve().parent

#: Base seeds looked at while the skills, scenes, baselines and defaults were tuned (DESIGN.md
#: section 11, issue 12): no reported result may use them. 2021 was the seed of the book's page
#: *Table II* while the defaults were still being changed (a fresh seed has replaced it); 11-14
#: tuned the rotation in contact (``lfd.skill``'s ``rotation_input``, ``residual_cap``, reg).
#: The five large ones were the fresh seeds of the results reported before mount_gear's teacher
#: slid the gear to the tunnel's end wall (:data:`lfd.sim.teacher.SLIDE_END_FORCE`): that change
#: came from the failures of the 100-trial sweep on 2071289763, so all five are retired.
#: 1777718487 was the 100-trial sweep's seed when the identified plant became the default: its
#: first Press-PCB failures (an edge touching the board before the press) set the
#: wrench-balance integral's gain, so it is retired too (its sweep was stopped, never reported).
TUNING_SEEDS: tuple[int, ...] = (0, 1, 3, 7, 11, 12, 13, 14, 1000, 2000, 2021, 3000,
                                 715013975, 771008853, 1160507998, 1613353810, 2071289763,
                                 1777718487)

#: Subpackages of lfd whose every file can change a result: the simulation (scenes, teacher,
#: controller) and the evaluation (methods, baselines, trials, sweeps).
RESULT_TREES: tuple[str, ...] = ("sim", "eval")

#: Files of the core (``lfd/*.py``) that change no number: this module (it stamps, it does not
#: compute) and ``__main__`` (it only starts the CLI). ``lfd/paper`` (the book's pages) and
#: ``lfd/cli`` (argument parsing) are left out for the same reason.
NOT_RESULTS: tuple[str, ...] = ("provenance.py", "__main__.py")


def versions(names: tuple[str, ...] | list[str] | None = None) -> dict[str, str]:
    """Versions of lfd, its numerical dependencies and Python: ``{"lfd": ..., "mujoco": ...,
    "numpy": ..., "scipy": ..., "pin": ..., "python": ...}``.

    ``names``: the keys to return, in that order (default all of the above); a distribution
    that is not installed is left out.
    """
    out: dict[str, str] = {"lfd": lfd.__version__}
    for dist in DISTRIBUTIONS:
        try:
            out[dist] = metadata.version(dist)
        except metadata.PackageNotFoundError:
            continue
    out["python"] = platform.python_version()
    if names is None:
        return out
    unknown = [n for n in names if n not in ("lfd", "python", *DISTRIBUTIONS)]
    if unknown:
        raise ValueError(f"versions: unknown names {unknown}; known: lfd, "
                         f"{', '.join(DISTRIBUTIONS)}, python")
    return {n: out[n] for n in names if n in out}


def git_commit() -> str:
    """The full commit hash of ``HEAD`` of the git checkout whose top level holds this ``lfd``
    package; ``""`` if lfd is not inside a git checkout of its own or git is not available."""
    root = PACKAGE_DIR.parent
    try:
        top = subprocess.run(["git", "rev-parse", "--show-toplevel"], cwd=root,
                             capture_output=True, text=True, timeout=10)
        if top.returncode != 0 or Path(top.stdout.strip()).resolve() != root:
            return ""
        head = subprocess.run(["git", "rev-parse", "HEAD"], cwd=root, capture_output=True,
                              text=True, timeout=10)
    except (OSError, subprocess.SubprocessError):
        return ""
    return head.stdout.strip() if head.returncode == 0 else ""


def git_dirty(root: str | Path | None = None) -> bool | None:
    """Whether the git checkout holding lfd has uncommitted changes (tracked or untracked files)
    to what :func:`results_hash` covers: the core's files but :data:`NOT_RESULTS`, the
    :data:`RESULT_TREES` and the demonstrations under ``root`` (default
    :func:`lfd.paths.demo_root`) when they lie in the checkout. ``None`` if lfd is not in a git
    checkout of its own (as for :func:`git_commit`)."""
    top = PACKAGE_DIR.parent
    if not git_commit():
        return None
    specs = [":(glob)lfd/*.py", *(f":(exclude)lfd/{n}" for n in NOT_RESULTS),
             *(f"lfd/{t}" for t in RESULT_TREES)]
    demos = _demo_dir(root).resolve()
    if demos.is_relative_to(top):
        specs.append(demos.relative_to(top).as_posix())
    try:
        out = subprocess.run(["git", "status", "--porcelain", "--", *specs], cwd=top,
                             capture_output=True, text=True, timeout=30)
    except (OSError, subprocess.SubprocessError):
        return None
    return bool(out.stdout.strip()) if out.returncode == 0 else None


def _demo_dir(root: str | Path | None) -> Path:
    return demo_root() if root is None else Path(root)


def _digest(files: Mapping[str, Path | str], tag: str) -> str:
    """SHA-256 over ``tag`` and, sorted by name, each name with its length and the file's bytes
    (or, for a ``str`` value, that digest): a renamed or moved file changes it too."""
    h = hashlib.sha256(tag.encode())
    for name in sorted(files):
        rel, v = name.encode(), files[name]
        data = v.encode() if isinstance(v, str) else Path(v).read_bytes()
        h.update(len(rel).to_bytes(8, "little") + rel)
        h.update(len(data).to_bytes(8, "little") + data)
    return h.hexdigest()


def result_sources() -> dict[str, Path]:
    """The files that :func:`code_hash` covers, by path relative to the package directory: the
    core's ``lfd/*.py`` but :data:`NOT_RESULTS`, and every file of :data:`RESULT_TREES` (a scene
    file that is not Python counts too) but compiled caches (``__pycache__``, ``*.pyc``)."""
    files = {p.name: p for p in PACKAGE_DIR.glob("*.py") if p.name not in NOT_RESULTS}
    for tree in RESULT_TREES:
        for p in (PACKAGE_DIR / tree).rglob("*"):
            if p.is_file() and "__pycache__" not in p.parts and p.suffix != ".pyc":
                files[p.relative_to(PACKAGE_DIR).as_posix()] = p
    return files


def code_hash() -> str:
    """SHA-256 (hex) of the sources that can change a result (:func:`result_sources`): path,
    length and bytes of each file, sorted by path. It changes with the code, committed or not,
    and not with the book's pages (``lfd/paper``), the CLI (``lfd/cli``) or this module."""
    return _digest(result_sources(), "lfd.code/1")


def demos_hash(root: str | Path | None = None) -> str:
    """SHA-256 (hex) of the demonstration dataset the skills are learned from (``root``, default
    :func:`lfd.paths.demo_root`, the directory the trials read): for every file that
    :func:`lfd.demo.load_demos` would load from a skill's directory (``<skill>/*.npz|*.csv``),
    its path and :func:`lfd.demo.content_digest`, the digest that the manifest records and
    ``lfd verify`` checks (so the zip container's timestamps do not count). The manifest's own
    bookkeeping (seeds, teacher settings) is not hashed: what is learned is the files. A missing
    dataset hashes as an empty one."""
    from lfd.demo import content_digest  # deferred: numpy and the demo format, only when needed

    d = _demo_dir(root)
    files = {}
    if d.is_dir():
        for skill in sorted(p for p in d.iterdir() if p.is_dir()):
            for f in skill.iterdir():
                if f.suffix.lower() in (".npz", ".csv"):
                    files[f"{skill.name}/{f.name}"] = content_digest(f)
    return _digest(files, "lfd.demos/1")


def results_hash(root: str | Path | None = None, *, code: str | None = None,
                 demos: str | None = None) -> str:
    """SHA-256 (hex) of exactly what can change a stored result: :func:`code_hash` (the core,
    ``lfd/sim``, ``lfd/eval``) and :func:`demos_hash` of the dataset under ``root``. ``code``,
    ``demos``: those two digests if already computed. Not covered: package versions (recorded
    beside, pinned by ``environment.lock``) and the ablations' extra demonstrations
    (``data/extra_demos``, generated by the hashed code from recorded seeds and listed with
    their digests in the ablation record)."""
    code = code_hash() if code is None else code
    demos = demos_hash(root) if demos is None else demos
    return hashlib.sha256(f"lfd.results/1\ncode {code}\ndemos {demos}\n".encode()).hexdigest()


def check_seed_drawn(seed: int, seed_drawn: str | None) -> str | None:
    """``seed_drawn`` checked for a result on base seed ``seed``: ``None`` (a tuning result), or
    a date ``YYYY-MM-DD`` not after today (UTC) and a seed not in :data:`TUNING_SEEDS`;
    ``ValueError`` (one line) otherwise."""
    if seed_drawn is None:
        return None
    try:
        day = date.fromisoformat(str(seed_drawn))
    except ValueError:
        raise ValueError(f"seed_drawn must be a date YYYY-MM-DD, got {seed_drawn!r}") from None
    if len(str(seed_drawn)) != 10:
        raise ValueError(f"seed_drawn must be a date YYYY-MM-DD, got {seed_drawn!r}")
    if day > datetime.now(UTC).date():
        raise ValueError(f"seed_drawn {seed_drawn} is in the future")
    if int(seed) in TUNING_SEEDS:
        raise ValueError(f"base seed {seed} is a tuning seed "
                         f"({', '.join(map(str, TUNING_SEEDS))}): it cannot be a fresh one")
    return day.isoformat()


def stamp(seed: int, seed_drawn: str | None = None, *, root: str | Path | None = None) -> dict:
    """The ``"provenance"`` block of a stored result (module docstring): commit, dirty,
    results_hash (with code_hash and demos_hash), versions, created, seed, seed_drawn and
    tuning (``seed_drawn is None``). ``seed_drawn`` is checked (:func:`check_seed_drawn`);
    ``root``: the demonstration dataset (default :func:`lfd.paths.demo_root`)."""
    drawn = check_seed_drawn(seed, seed_drawn)
    code, demos = code_hash(), demos_hash(root)
    return {"commit": git_commit(), "dirty": git_dirty(root),
            "results_hash": results_hash(code=code, demos=demos), "code_hash": code,
            "demos_hash": demos, "versions": versions(),
            "created": datetime.now(UTC).isoformat(timespec="seconds"),
            "seed": int(seed), "seed_drawn": drawn, "tuning": drawn is None}
