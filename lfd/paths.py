"""Where the data directories are found (one rule for demonstrations and results)."""

from __future__ import annotations

import os
from pathlib import Path

__all__ = ["DEMO_ROOT_ENV", "data_dir", "demo_root"]

#: Environment variable that overrides the root of the demonstration dataset.
DEMO_ROOT_ENV = "LFD_DEMO_ROOT"


def data_dir(name: str, env: str) -> Path:
    """``$env`` if set, else ``data/<name>`` of the working directory if it exists, else
    ``data/<name>`` of the repository holding ``lfd``."""
    value = os.environ.get(env)
    if value:
        return Path(value)
    cwd = Path("data") / name
    if cwd.is_dir():
        return cwd
    return Path(__file__).resolve().parents[1] / "data" / name


def demo_root() -> Path:
    """Root of the demonstration dataset (``<skill>/demo_*.npz`` and its manifest):
    ``$LFD_DEMO_ROOT`` if set, else ``data/demos`` of the working directory if it exists, else
    ``data/demos`` of the repository holding ``lfd`` (:func:`data_dir`)."""
    return data_dir("demos", DEMO_ROOT_ENV)
