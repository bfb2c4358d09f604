"""Where a result came from: package versions, the git commit and a digest of lfd's own source.

Every file that keeps results (a sweep's JSON record, the demonstration manifest, the assembly
chain's record, a Table II run) stamps itself with these, from one place:

:func:`versions`
    ``{lfd, mujoco, numpy, scipy, pin, python}``: lfd's ``__version__`` and the installed
    distributions' versions read with :mod:`importlib.metadata` (so this core module never imports
    MuJoCo or Pinocchio); a package that is not installed is left out.
:func:`git_commit`
    the commit (``HEAD``) of the git checkout that holds this ``lfd`` package, ``""`` when lfd
    is not in a git checkout (an installed wheel) or git is missing.
:func:`source_hash`
    SHA-256 over lfd's own ``.py`` files (relative path and bytes, sorted by path): it changes
    exactly when the code changes, committed or not, which the commit alone does not tell.
"""

from __future__ import annotations

import hashlib
import importlib.metadata as metadata
import platform
import subprocess
from pathlib import Path

import lfd

__all__ = ["DISTRIBUTIONS", "versions", "git_commit", "source_hash"]

#: Distribution names whose versions :func:`versions` records, after ``lfd``, in this order
#: (``pin`` is Pinocchio's distribution).
DISTRIBUTIONS: tuple[str, ...] = ("mujoco", "numpy", "scipy", "pin")

#: The directory of the ``lfd`` package.
PACKAGE_DIR = Path(lfd.__file__).resolve().parent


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


def source_hash() -> str:
    """SHA-256 (hex) over lfd's ``.py`` source files: for each file, sorted by its path relative
    to the package directory, the path, its length and its bytes (so a renamed or moved file
    changes the digest too)."""
    h = hashlib.sha256()
    files = {p.relative_to(PACKAGE_DIR).as_posix(): p for p in PACKAGE_DIR.rglob("*.py")}
    for name in sorted(files):
        rel, data = name.encode(), files[name].read_bytes()
        h.update(len(rel).to_bytes(8, "little") + rel)
        h.update(len(data).to_bytes(8, "little") + data)
    return h.hexdigest()
