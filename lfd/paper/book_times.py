"""How long each page of the book runs, in the reference build and in classroom mode.

Both builds execute through jupyter-cache (``execute_notebooks: cache``), which stores with every
executed notebook the seconds its execution took (``execution_seconds``, written by myst-nb).
After a build, :func:`record` reads those records from the build's cache
(``<build>/.jupyter_cache``) and writes one small JSON per mode (:data:`TIMES_DIR`,
``normal.json`` and ``classroom.json``); the intro page reads both with :func:`times_table`. The
nox sessions ``book`` and ``book_classroom`` do this (each builds into its own directory, so the
two caches never mix: a notebook's cache key is its code, not the environment it ran in).

A page whose code did not change since the last build is not executed again; its time is that
of its last execution, which is the time of the code it has.
"""

from __future__ import annotations

import json
import os
import platform
from pathlib import Path

import pandas as pd
import yaml
from jupyter_cache import get_cache

__all__ = ["MODES", "TIMES_DIR", "toc_pages", "page_times", "record", "load", "times_table",
           "times_note"]

#: The two builds: the reference one (``nox -s book``), classroom mode (``nox -s book_classroom``).
MODES = ("normal", "classroom")
#: Where the JSON of each mode lives, relative to the book's folder (``book/_times``).
TIMES_DIR = "_times"


def toc_pages(toc: str | Path = "_toc.yml") -> list[str]:
    """The pages of the book's table of contents (``_toc.yml``), in reading order."""
    doc = yaml.safe_load(Path(toc).read_text())
    pages = [doc["root"]]
    for part in doc.get("parts", []):
        pages += [ch["file"] for ch in part.get("chapters", [])]
    return [str(p).removesuffix(".md") for p in pages]


def page_times(cache_dir: str | Path, book_dir: str | Path) -> dict[str, dict]:
    """``{page: {"seconds": s, "executed": ISO time}}`` of every page of ``book_dir`` found in the
    jupyter-cache at ``cache_dir``: its latest record, the execution the build used."""
    book = Path(book_dir).resolve()
    pages = {p.resolve(): p.stem for p in book.glob("*.md")}
    out: dict[str, dict] = {}
    cache = get_cache(str(cache_dir))
    for rec in sorted(cache.list_cache_records(), key=lambda r: r.created):
        page = pages.get(Path(rec.uri).resolve())
        seconds = (rec.data or {}).get("execution_seconds")
        if page is None or seconds is None:
            continue
        out[page] = {"seconds": round(float(seconds), 2), "executed": rec.created.isoformat()}
    return out


def record(mode: str, cache_dir: str | Path, book_dir: str | Path = "book",
           out: str | Path | None = None) -> Path:
    """Write the page times of the build whose cache is ``cache_dir`` as ``<out>`` (default
    ``book/_times/<mode>.json``); return its path. Raises if the cache holds no page."""
    if mode not in MODES:
        raise ValueError(f"mode must be one of {MODES}, got {mode!r}")
    times = page_times(cache_dir, book_dir)
    if not times:
        raise FileNotFoundError(f"no executed page of {book_dir} in the cache {cache_dir}")
    path = Path(out) if out is not None else Path(book_dir) / TIMES_DIR / f"{mode}.json"
    path.parent.mkdir(parents=True, exist_ok=True)
    doc = {"mode": mode, "cpu_count": os.cpu_count(), "processor": platform.processor()
           or platform.machine(), "pages": dict(sorted(times.items()))}
    path.write_text(json.dumps(doc, indent=1) + "\n")
    return path


def load(mode: str, times_dir: str | Path = TIMES_DIR) -> dict | None:
    """The recorded times of ``mode`` (:func:`record`), or ``None`` if that build never ran."""
    path = Path(times_dir) / f"{mode}.json"
    return json.loads(path.read_text()) if path.exists() else None


def times_table(pages: list[str], times_dir: str | Path = TIMES_DIR) -> pd.DataFrame:
    """Seconds of each page in both modes (NaN: not recorded), in the book's order ``pages``,
    with a total row; ``attrs["recorded"]`` says when each mode's latest page ran."""
    cols, recorded = {}, {}
    for mode in MODES:
        doc = load(mode, times_dir) or {"pages": {}}
        cols[f"{mode} [s]"] = {p: doc["pages"].get(p, {}).get("seconds") for p in pages}
        stamps = [v["executed"] for v in doc["pages"].values()]
        recorded[mode] = max(stamps)[:16].replace("T", " ") if stamps else None
    df = pd.DataFrame(cols, index=pd.Index(pages, name="page"), dtype=float)
    df.loc["total"] = df.sum(min_count=1)
    df.attrs["recorded"] = recorded
    return df


def times_note(table: pd.DataFrame) -> str:
    """One sentence for the intro page: when each mode was recorded and its total."""
    parts = []
    for mode in MODES:
        when, total = table.attrs["recorded"].get(mode), table.loc["total", f"{mode} [s]"]
        if when is None:
            parts.append(f"the {mode} build has not been recorded yet")
        else:
            parts.append(f"the {mode} build ran its pages in {total / 60:.1f} min of execution "
                         f"(latest page executed {when} UTC)")
    return "Here " + "; ".join(parts) + "."
