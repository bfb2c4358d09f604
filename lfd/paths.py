"""Where the data directories are found (one rule for demonstrations and results)."""

from __future__ import annotations

import os
from pathlib import Path

__all__ = ["data_dir"]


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
