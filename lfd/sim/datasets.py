"""Demonstration datasets of the seven skills, recorded from the simulated kinesthetic teacher.

:func:`generate_demos` makes ``n`` randomised trials of a skill (:func:`lfd.sim.tasks.make`),
lets the teacher (:func:`lfd.sim.teacher.demonstrate`) demonstrate each, keeps only the
demonstrations that pass the task's **physical** success check (``task.check()``, measured at the
parts) and retries failed ones with the next derived seed. Files: ``<out_dir>/demo_000.npz``, ...
(the ``lfd.demo`` format of :mod:`lfd.demo`); the bookkeeping goes into ``manifest.json`` in the
parent directory of ``out_dir`` (``data/demos/manifest.json`` for the default layout
``data/demos/<skill>/``).

Seeds. Attempt ``j`` of skill ``s`` with dataset seed ``S`` uses the task seed
``derive_seed(s, S, j, 0)`` (part poses, friction, breakaway forces, sensor noise, start pose)
and the teacher seed ``derive_seed(s, S, j, 1)`` (timing, path bow, aim error, tremor):
``numpy.random.SeedSequence([S, index of s in TABLE_I_M, j, stream]).generate_state(1)[0]``.
Both are recorded per file and per discarded attempt, so every demonstration can be redone alone
(``demonstrate(make(skill, task_seed, plant=RECORDING_PLANT), teacher_seed)``, on the ideal plant:
:data:`lfd.sim.tasks.params.RECORDING_PLANT`).

Reproducibility. On the same machine (same packages, single-threaded MuJoCo) a regeneration
reproduces every array and every metadata value bit for bit. The manifest's ``sha256`` is the
digest of a file's *content* (:func:`content_digest`: array names, dtypes, shapes and bytes, and
the metadata without the archive's write time ``created``; defined in :mod:`lfd.demo`, the
format's module, and re-exported here): the ``.npz`` container itself holds
zip timestamps and the write time, so its bytes differ between two regenerations while its
content does not. The manifest has no timestamps: regenerating reproduces it byte for byte.
:func:`verify_manifest` re-checks a dataset against its manifest.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np

from lfd.demo import Demo, DemoFormatError, check_plausible, content_digest, load_demos
from lfd.io import json_ready, load_archive, write_atomic
from lfd.paths import demo_root
from lfd.provenance import versions
from lfd.sim import teacher
from lfd.sim.tasks import make
from lfd.sim.tasks.params import DEFAULT_PERCEPTION, RECORDING_PLANT, perception_level

__all__ = [
    "TABLE_I_M",
    "MANIFEST_NAME",
    "derive_seed",
    "content_digest",
    "generate_demos",
    "verify_manifest",
    "verify_dataset",
]

#: Number of demonstrations per skill (paper Table I, column M), in Table I order.
TABLE_I_M: dict[str, int] = {
    "grasp_gear": 3,
    "mount_gear": 3,
    "pick_shaft": 3,
    "insert_shaft": 2,
    "pick_peg": 3,
    "slide_peg": 2,
    "press_pcb": 4,
}
#: File name of the manifest in the dataset root.
MANIFEST_NAME = "manifest.json"
MANIFEST_FORMAT = "lfd.demos.manifest"
MANIFEST_VERSION = 1
_DEMO_KIND = "lfd.demo"


def derive_seed(skill: str, seed: int, attempt: int, stream: int) -> int:
    """The 32-bit seed of ``stream`` (0: task, 1: teacher) of ``attempt`` (see module doc)."""
    if skill not in TABLE_I_M:
        raise ValueError(f"unknown skill {skill!r}; known: {', '.join(TABLE_I_M)}")
    if seed < 0 or attempt < 0 or stream < 0:
        raise ValueError("seed, attempt and stream must be non-negative integers")
    key = [int(seed), list(TABLE_I_M).index(skill), int(attempt), int(stream)]
    return int(np.random.SeedSequence(key).generate_state(1)[0])


def _package_versions() -> dict[str, str]:
    return versions(("lfd", "mujoco", "pin", "numpy", "scipy"))


def _write_json(path: Path, obj) -> None:
    write_atomic(path, json.dumps(obj, indent=1, sort_keys=True, allow_nan=False) + "\n")


def _read_manifest(path: Path) -> dict:
    if not path.exists():
        return {"format": MANIFEST_FORMAT, "version": MANIFEST_VERSION, "skills": {}}
    try:
        m = json.loads(path.read_text())
    except json.JSONDecodeError as e:
        raise ValueError(f"{path}: corrupt manifest ({e}); delete it to start afresh") from None
    if (not isinstance(m, dict) or m.get("format") != MANIFEST_FORMAT
            or m.get("version") != MANIFEST_VERSION or not isinstance(m.get("skills"), dict)):
        raise ValueError(f"{path}: not an {MANIFEST_FORMAT} v{MANIFEST_VERSION} manifest")
    return m


def generate_demos(
    skill: str,
    n: int | None = None,
    seed: int = 0,
    out_dir: str | Path | None = None,
    progress: bool = True,
    *,
    params=None,
    max_attempts: int | None = None,
    manifest: str | Path | bool | None = None,
    overwrite: bool = False,
    perception: str = DEFAULT_PERCEPTION,
) -> tuple[list[Demo], dict]:
    """Record ``n`` successful demonstrations of ``skill`` and write them to ``out_dir``.

    Parameters
    ----------
    skill:
        One of :data:`TABLE_I_M`.
    n:
        Number of demonstrations to keep (default: the paper's M, :data:`TABLE_I_M`).
    seed:
        Dataset seed; the attempts' task and teacher seeds derive from it (:func:`derive_seed`).
    out_dir:
        Directory of the files (default :func:`lfd.paths.demo_root` ``/<skill>``); created if
        needed.
    progress:
        Show a progress bar (tqdm) on stderr.
    params:
        :class:`lfd.sim.teacher.TeacherParams` (default parameters if None).
    max_attempts:
        Give up (``RuntimeError`` listing the failure reasons) after this many attempts
        (default ``3 n + 5``).
    manifest:
        Path of the manifest to update (default ``<out_dir>/../manifest.json``); ``False``
        writes none.
    overwrite:
        A directory that already holds demonstrations is refused (``FileExistsError``, before
        any simulation) unless ``overwrite`` is true. Even then only files that an earlier run
        wrote (listed in the manifest's entry for this skill) are replaced or, when this run
        keeps fewer, removed (they would otherwise be loaded with the new ones); any other
        ``demo_*.npz`` is refused, never deleted.
    perception:
        Level of the task frames recorded with each demonstration
        (:data:`lfd.sim.tasks.params.PERCEPTION`; default ``calibrated``: the cell's frames are
        measured, not known); the teacher's hand follows the true parts. Recorded in the
        manifest entry.

    Returns
    -------
    (demos, entry):
        The kept demonstrations (as saved) and this skill's manifest entry.
    """
    if skill not in TABLE_I_M:
        raise ValueError(f"unknown skill {skill!r}; known: {', '.join(TABLE_I_M)}")
    n = TABLE_I_M[skill] if n is None else int(n)
    if n < 1:
        raise ValueError(f"n must be >= 1, got {n}")
    if int(seed) < 0:
        raise ValueError(f"seed must be >= 0, got {seed}")
    params = teacher.TeacherParams() if params is None else params
    level = perception_level(perception).name
    out_dir = demo_root() / skill if out_dir is None else Path(out_dir)
    max_attempts = 3 * n + 5 if max_attempts is None else int(max_attempts)
    mpath = None
    if manifest is not False:
        mpath = out_dir.parent / MANIFEST_NAME if manifest in (None, True) else Path(manifest)
    replaceable = _check_out_dir(skill, out_dir, mpath, overwrite)

    kept: list[tuple[int, int, int, Demo]] = []
    discards: list[dict] = []
    bar = None
    if progress:
        from tqdm import tqdm  # deferred: only the progress bar needs tqdm

        bar = tqdm(total=n, desc=f"demos {skill}", unit="demo", file=sys.stderr)
    attempt = 0
    try:
        while len(kept) < n:
            if attempt >= max_attempts:
                reasons = ", ".join(f"{d['reason']}" for d in discards)
                raise RuntimeError(
                    f"{skill}: only {len(kept)} of {n} demonstrations passed the task check "
                    f"after {attempt} attempts (failures: {reasons})"
                )
            ts = derive_seed(skill, seed, attempt, 0)
            hs = derive_seed(skill, seed, attempt, 1)
            task = make(skill, ts, perception=level, plant=RECORDING_PLANT)
            demo = teacher.demonstrate(task, hs, params)
            demo.meta["attempt"] = attempt
            demo.meta["dataset_seed"] = int(seed)
            if demo.meta["success"]:
                kept.append((attempt, ts, hs, demo))
                if bar is not None:
                    bar.update(1)
            else:
                chk = demo.meta["check"]
                discards.append({"attempt": attempt, "task_seed": ts, "teacher_seed": hs,
                                 "reason": chk["reason"], "metrics": json_ready(chk["metrics"])})
            if bar is not None:
                bar.set_postfix(discarded=len(discards))
            attempt += 1
    finally:
        if bar is not None:
            bar.close()

    out_dir.mkdir(parents=True, exist_ok=True)
    files = []
    written = set()
    for i, (att, ts, hs, demo) in enumerate(kept):
        path = demo.save(out_dir / f"demo_{i:03d}.npz")
        written.add(path.name)
        files.append({
            "file": path.name,
            "attempt": att,
            "task_seed": ts,
            "teacher_seed": hs,
            "sha256": content_digest(path),
            "steps": demo.T,
            "duration_s": demo.meta["duration"],
            "check": json_ready(demo.meta["check"]),
        })
    for stale in sorted(out_dir.glob("demo_*.npz")):
        if stale.name not in written and stale.name in replaceable:
            stale.unlink()
    demos = [d for _, _, _, d in kept]
    entry = {
        "dir": out_dir.name,
        "n": n,
        "seed": int(seed),
        "kept": len(kept),
        "discarded": len(discards),
        "attempts": attempt,
        "discards": discards,
        "files": files,
        "T_nominal_s": float(demos[0].meta["T_nominal"]),
        "stage_names": demos[0].meta["stage_names"],
        "frames": demos[0].meta["frames"],
        "perception": level,
        "teacher": json_ready(params.to_dict()),
        "packages": _package_versions(),
    }
    if mpath is not None:
        m = _read_manifest(mpath)
        m["skills"][skill] = entry
        m["skills"] = dict(sorted(m["skills"].items(), key=lambda kv: list(TABLE_I_M).index(kv[0])
                                  if kv[0] in TABLE_I_M else len(TABLE_I_M)))
        _write_json(mpath, m)
    return demos, entry


def _check_out_dir(skill: str, out_dir: Path, mpath: Path | None, overwrite: bool) -> set[str]:
    """The files of ``out_dir`` that a run may replace or remove (see ``overwrite`` of
    :func:`generate_demos`); raises ``FileExistsError`` before any work otherwise."""
    present = sorted(p.name for p in out_dir.glob("demo_*.npz")) if out_dir.is_dir() else []
    if not present:
        return set()
    shown = ", ".join(present[:3]) + (", ..." if len(present) > 3 else "")
    if not overwrite:
        raise FileExistsError(
            f"{out_dir} already holds {len(present)} demonstration(s) ({shown}); pass --force "
            "to replace them, or choose another --out")
    listed: set[str] = set()
    if mpath is not None and mpath.exists():
        entry = _read_manifest(mpath)["skills"].get(skill) or {}
        if entry.get("dir", skill) == out_dir.name:
            listed = {f["file"] for f in entry.get("files", [])}
    foreign = [f for f in present if f not in listed]
    if foreign:
        raise FileExistsError(
            f"{out_dir / foreign[0]} was not written by lfd demos (it is not in "
            f"{mpath or 'a manifest'}); move it away, lfd demos replaces only its own files")
    return listed


def verify_manifest(root: str | Path | None = None) -> list[str]:
    """Problems of the dataset under ``root`` (default :func:`lfd.paths.demo_root`) w.r.t. its
    manifest (empty list: all good): missing or extra files (every ``*.npz`` and ``*.csv`` that
    :func:`lfd.demo.load_demos` would load), content digests or step counts that differ, a
    malformed manifest."""
    root = demo_root() if root is None else Path(root)
    mpath = root / MANIFEST_NAME
    if not mpath.exists():
        return [f"{mpath}: no manifest"]
    try:
        m = _read_manifest(mpath)
    except ValueError as e:
        return [str(e)]
    problems = []
    for skill, entry in m["skills"].items():
        try:
            d = root / entry.get("dir", skill)
            files = entry["files"]
            listed = {f["file"] for f in files}
            kept = entry["kept"]
        except (AttributeError, KeyError, TypeError) as e:
            problems.append(f"{mpath}: entry {skill!r} is malformed ({type(e).__name__}: {e})")
            continue
        present = ({p.name for p in d.iterdir() if p.suffix.lower() in (".npz", ".csv")}
                   if d.is_dir() else set())
        for extra in sorted(present - listed):
            problems.append(f"{skill}: {extra} is not in the manifest")
        for f in files:
            p = d / f["file"]
            if not p.exists():
                problems.append(f"{skill}: {f['file']} is missing")
                continue
            if content_digest(p) != f["sha256"]:
                problems.append(f"{skill}: {f['file']} content differs from the manifest")
            steps = len(load_archive(p, _DEMO_KIND, (1,))[0]["t"])
            if steps != f["steps"]:
                problems.append(f"{skill}: {f['file']} has {steps} steps, manifest {f['steps']}")
        if kept != len(files):
            problems.append(f"{skill}: kept = {kept} but {len(files)} files")
    return problems


def verify_dataset(path: str | Path) -> list[str]:
    """Problems of a dataset (empty list: all good), for ``lfd verify``: ``path`` is a dataset
    root (one directory per skill, optionally a manifest) or one skill's directory. Every file
    must load (:func:`lfd.demo.load_demos`), be of the skill its directory names and be
    plausible (:func:`lfd.demo.check_plausible`); with a manifest, :func:`verify_manifest` too."""
    path = Path(path)
    if not path.is_dir():
        return [f"{path}: not a directory"]
    dirs = [path] if any(p.suffix.lower() in (".npz", ".csv") for p in path.iterdir()) else \
        sorted(p for p in path.iterdir() if p.is_dir() and not p.name.startswith("."))
    if not dirs:
        return [f"{path}: no demonstrations (*.npz, *.csv) and no skill directories"]
    problems = []
    for d in dirs:
        skill = d.name if d.name in TABLE_I_M else None
        try:
            demos = load_demos(d, skill=skill)
        except (DemoFormatError, FileNotFoundError) as e:
            problems.append(str(e))
            continue
        for demo in demos:
            try:
                check_plausible(demo)
            except DemoFormatError as e:
                problems.append(str(e))
    root = path if (path / MANIFEST_NAME).exists() else path.parent
    if (root / MANIFEST_NAME).exists():
        problems += verify_manifest(root)
    return problems
