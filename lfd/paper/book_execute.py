"""Execute the book's pages into a build's jupyter-cache, several at a time, before the build.

jupyter-book 1 (myst-nb, ``execute_notebooks: cache``) executes the pages one after the other
while Sphinx reads them. :func:`execute` does the same work beforehand, ``jobs`` pages at a
time, and stores each executed page in the build's cache exactly as myst-nb would (the same
reader, hence the same cache key; the same executor, working directory, timeout and
``execution_seconds``). The build that follows finds every page in the cache and only renders
it. ``nox -s book_classroom`` does this (classroom mode); the reference build (``nox -s book``)
executes its pages one at a time inside jupyter-book, so that its timings are not shared with
another page.

A page that fails stops the run (its traceback is printed, the command exits non-zero), as it
would fail the build: exercises' solutions are executed cells like any other.
"""

from __future__ import annotations

import json
import multiprocessing
import os
import resource
import time
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from pathlib import Path

import nbformat
import yaml

__all__ = ["read_page", "pending", "execute", "children_cpu_seconds"]

#: The recorded page times, relative to the book (:data:`lfd.paper.book_times.TIMES_DIR`).
TIMES_DIR = "_times"


def _config(book: Path) -> dict:
    return yaml.safe_load((book / "_config.yml").read_text()) or {}


def read_page(path: str | Path, extensions=()) -> nbformat.NotebookNode:
    """A MyST page as the notebook myst-nb reads from it (its reader, the book's MyST
    extensions), so that its jupyter-cache key is the one the build looks up."""
    from myst_nb.core.read import read_myst_markdown_notebook  # deferred: loads Sphinx
    from myst_parser.config.main import MdParserConfig  # deferred: as above

    text = Path(path).read_text("utf8")
    return read_myst_markdown_notebook(text, config=MdParserConfig(enable_extensions=set(
        extensions)), add_source_map=True, path=str(path))


def _cached_by_build(nb: nbformat.NotebookNode) -> bool:
    """Whether the build executes this page through the cache (no ``execution_mode: force``
    or ``off`` of its own) and it has code at all."""
    mode = (nb.metadata.get("mystnb") or {}).get("execution_mode", "cache")
    return mode in ("cache", "auto") and any(c.cell_type == "code" for c in nb.cells)


def pending(book: str | Path, cache_dir: str | Path) -> list[tuple[str, Path]]:
    """The pages of ``book``'s table of contents that the build would execute (not in the
    cache at ``cache_dir`` with their current code), longest first by the last recorded times
    of either mode (``book/_times``), as ``(page, path)``."""
    from jupyter_cache import get_cache  # deferred: loads SQLAlchemy

    from lfd.paper.book_times import toc_pages  # deferred: pandas

    book = Path(book).resolve()
    extensions = (_config(book).get("parse") or {}).get("myst_enable_extensions", [])
    cache = get_cache(str(cache_dir))
    seconds: dict[str, float] = {}
    for mode in ("normal", "classroom"):  # classroom last: it wins where both are recorded
        path = book / TIMES_DIR / f"{mode}.json"
        if path.exists():
            seconds.update({p: r["seconds"] for p, r in json.loads(path.read_text())["pages"]
                            .items()})
    out = []
    for page in toc_pages(book / "_toc.yml"):
        path = book / f"{page}.md"
        nb = read_page(path, extensions)
        if not _cached_by_build(nb):
            continue
        try:
            cache.match_cache_notebook(nb)
        except KeyError:
            out.append((page, path))
    return sorted(out, key=lambda p: -seconds.get(p[0], 0.0))


def children_cpu_seconds() -> float:
    """CPU seconds (user + system) of this process' finished children and theirs (the workers
    and the kernels they ran): the work of a run, whatever else the machine was doing."""
    ru = resource.getrusage(resource.RUSAGE_CHILDREN)
    return ru.ru_utime + ru.ru_stime


def _run(path: str, extensions: list[str], timeout: int) -> tuple[str, float, float, str | None]:
    """Execute one page as myst-nb does (in a worker process): its notebook as JSON text, its
    seconds, the CPU seconds of its kernel (and the kernel's children) and its traceback."""
    from jupyter_cache.executors.utils import single_nb_execution  # deferred: nbclient

    nb = read_page(path, extensions)
    timeout = (nb.metadata.get("mystnb") or {}).get("execution_timeout", timeout)
    cpu = children_cpu_seconds()
    result = single_nb_execution(nb, cwd=str(Path(path).parent), allow_errors=False,
                                 timeout=timeout, meta_override=True)
    cpu = children_cpu_seconds() - cpu
    return nbformat.writes(result.nb), result.time, cpu, result.exc_string


def execute(book: str | Path, cache_dir: str | Path, jobs: int | None = None,
            log=print) -> dict[str, float]:
    """Execute the :func:`pending` pages of ``book``, ``jobs`` at a time (default: the CPU
    count), into the jupyter-cache at ``cache_dir``; ``{page: seconds}`` of those executed.

    Raises
    ------
    RuntimeError
        If a page fails (after printing its traceback); the pages still waiting are dropped
        (one already handed to a worker may still start), those running finish and are
        cached."""
    from jupyter_cache import get_cache  # deferred: loads SQLAlchemy
    from jupyter_cache.base import CacheBundleIn  # deferred: as above

    book = Path(book).resolve()
    config = _config(book)
    extensions = list((config.get("parse") or {}).get("myst_enable_extensions", []))
    timeout = (config.get("execute") or {}).get("timeout", 30)
    todo = pending(book, cache_dir)
    jobs = max(1, min(jobs or os.cpu_count() or 1, len(todo) or 1))
    cache = get_cache(str(cache_dir))
    log(f"executing {len(todo)} page(s), {jobs} at a time: {', '.join(p for p, _ in todo)}")
    t0, done, failed = time.perf_counter(), {}, []
    # fork where there is one: a worker only drives its page's kernel (nothing to re-import)
    methods = multiprocessing.get_all_start_methods()
    ctx = multiprocessing.get_context("fork" if "fork" in methods else "spawn")
    with ProcessPoolExecutor(max_workers=jobs, mp_context=ctx) as pool:
        futures = {pool.submit(_run, str(path), extensions, timeout): (page, path)
                   for page, path in todo}
        remaining = set(futures)
        while remaining:
            finished, remaining = wait(remaining, return_when=FIRST_COMPLETED)
            for fut in finished:
                if fut.cancelled():
                    continue
                page, path = futures[fut]
                text, seconds, cpu, error = fut.result()
                if error is not None:  # start nothing more; the running pages finish
                    failed.append(path)
                    for other in remaining:
                        other.cancel()
                    log(error)
                    continue
                cache.cache_notebook_bundle(
                    CacheBundleIn(nbformat.reads(text, as_version=4), str(path),
                                  data={"execution_seconds": seconds}),
                    check_validity=False, overwrite=True)
                done[page] = seconds
                log(f"{page:<22} {seconds:7.1f} s, CPU {cpu:6.1f} s "
                    f"(at {time.perf_counter() - t0:4.0f} s)")
    if failed:
        raise RuntimeError(f"executing {', '.join(map(str, failed))} failed (traceback above)")
    return done
