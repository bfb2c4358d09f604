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
(``demonstrate(make(skill, task_seed), teacher_seed)``).

Reproducibility. On the same machine (same packages, single-threaded MuJoCo) a regeneration
reproduces every array and every metadata value bit for bit. The manifest's ``sha256`` is the
digest of a file's *content* (:func:`content_digest`: array names, dtypes, shapes and bytes, and
the metadata without the archive's write time ``created``): the ``.npz`` container itself holds
zip timestamps and the write time, so its bytes differ between two regenerations while its
content does not. The manifest has no timestamps: regenerating reproduces it byte for byte.
:func:`verify_manifest` re-checks a dataset against its manifest.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import sys
import uuid
from pathlib import Path

import numpy as np

from lfd.demo import Demo
from lfd.io import json_ready, load_archive
from lfd.paths import demo_root
from lfd.sim import teacher
from lfd.sim.tasks import make

__all__ = [
    "TABLE_I_M",
    "MANIFEST_NAME",
    "derive_seed",
    "content_digest",
    "generate_demos",
    "verify_manifest",
    "demos_main",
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


def content_digest(path: str | Path) -> str:
    """SHA-256 of an ``lfd.demo`` archive's content: for every array (sorted by name) its name,
    dtype, shape and little-endian bytes, then the metadata as sorted JSON without the write
    time ``created``. Independent of the zip container's timestamps."""
    arrays, meta = load_archive(path, _DEMO_KIND, (1,))
    h = hashlib.sha256()
    for name in sorted(arrays):
        a = np.ascontiguousarray(arrays[name])
        if a.dtype.byteorder == ">":
            a = a.astype(a.dtype.newbyteorder("<"))
        h.update(name.encode())
        h.update(str(a.dtype.str).encode())
        h.update(json.dumps(list(a.shape)).encode())
        h.update(a.tobytes())
    meta = {k: v for k, v in meta.items() if k != "created"}
    h.update(json.dumps(meta, sort_keys=True, allow_nan=False).encode())
    return h.hexdigest()


def _package_versions() -> dict[str, str]:
    import mujoco
    import pinocchio
    import scipy

    import lfd

    return {"lfd": lfd.__version__, "mujoco": mujoco.__version__,
            "pin": pinocchio.__version__, "numpy": np.__version__, "scipy": scipy.__version__}


def _write_json(path: Path, obj) -> None:
    text = json.dumps(obj, indent=1, sort_keys=True, allow_nan=False) + "\n"
    tmp = path.with_name(f".{path.name}.{uuid.uuid4().hex}.tmp")
    try:
        with open(tmp, "w") as f:
            f.write(text)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


def _read_manifest(path: Path) -> dict:
    if not path.exists():
        return {"format": MANIFEST_FORMAT, "version": MANIFEST_VERSION, "skills": {}}
    try:
        m = json.loads(path.read_text())
    except json.JSONDecodeError as e:
        raise ValueError(f"{path}: corrupt manifest ({e}); delete it to start afresh") from None
    if m.get("format") != MANIFEST_FORMAT or m.get("version") != MANIFEST_VERSION:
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
        needed. Existing ``demo_*.npz`` files not rewritten by this run are removed (they would
        otherwise be loaded with the new ones).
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
    out_dir = demo_root() / skill if out_dir is None else Path(out_dir)
    max_attempts = 3 * n + 5 if max_attempts is None else int(max_attempts)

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
            task = make(skill, ts)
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
        if stale.name not in written:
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
        "teacher": json_ready(params.to_dict()),
        "packages": _package_versions(),
    }
    if manifest is not False:
        mpath = out_dir.parent / MANIFEST_NAME if manifest in (None, True) else Path(manifest)
        m = _read_manifest(mpath)
        m["skills"][skill] = entry
        m["skills"] = dict(sorted(m["skills"].items(), key=lambda kv: list(TABLE_I_M).index(kv[0])
                                  if kv[0] in TABLE_I_M else len(TABLE_I_M)))
        _write_json(mpath, m)
    return demos, entry


def verify_manifest(root: str | Path | None = None) -> list[str]:
    """Problems of the dataset under ``root`` (default :func:`lfd.paths.demo_root`) w.r.t. its
    manifest (empty list: all good): missing or extra files, content digests or step counts
    that differ."""
    root = demo_root() if root is None else Path(root)
    if not (root / MANIFEST_NAME).exists():
        return [f"{root / MANIFEST_NAME}: no manifest"]
    m = _read_manifest(root / MANIFEST_NAME)
    problems = []
    for skill, entry in m["skills"].items():
        d = root / entry.get("dir", skill)
        listed = {f["file"] for f in entry["files"]}
        present = {p.name for p in d.glob("demo_*.npz")} if d.is_dir() else set()
        for extra in sorted(present - listed):
            problems.append(f"{skill}: {extra} is not in the manifest")
        for f in entry["files"]:
            p = d / f["file"]
            if not p.exists():
                problems.append(f"{skill}: {f['file']} is missing")
                continue
            if content_digest(p) != f["sha256"]:
                problems.append(f"{skill}: {f['file']} content differs from the manifest")
            steps = len(load_archive(p, _DEMO_KIND, (1,))[0]["t"])
            if steps != f["steps"]:
                problems.append(f"{skill}: {f['file']} has {steps} steps, manifest {f['steps']}")
        if entry["kept"] != len(entry["files"]):
            problems.append(f"{skill}: kept = {entry['kept']} but {len(entry['files'])} files")
    return problems


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="lfd demos",
        description="Record demonstrations from the simulated kinesthetic teacher (only those "
        "that pass the task's physical check are kept) and update the manifest.",
    )
    p.add_argument("skill", help=f"one of {', '.join(TABLE_I_M)}, or 'all'")
    p.add_argument("--n", type=int, default=None,
                   help="demonstrations to keep (default: the paper's M of Table I)")
    p.add_argument("--seed", type=int, default=0, help="dataset seed (default 0)")
    p.add_argument("--out", type=Path, default=None,
                   help="output directory: the skill's directory (default data/demos/<skill>); "
                   "with 'all', the root holding one directory per skill (default data/demos). "
                   "The manifest is written to the parent of the skill directories.")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    return p


def demos_main(argv: list[str] | None = None) -> int:
    """``lfd demos SKILL|all [--n M] [--seed S] [--out DIR] [--quiet]``; returns the exit code."""
    args = _parser().parse_args(argv)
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
        demos, entry = generate_demos(s, args.n, args.seed, outs[s], progress=not args.quiet)
        steps = [d.T for d in demos]
        print(f"{s}: kept {entry['kept']}, discarded {entry['discarded']}, steps {steps} "
              f"-> {outs[s]}")
    return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(demos_main())
