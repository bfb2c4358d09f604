"""Regenerate the book's figure and table files (``lfd figures``, ``nox -s figures``).

Every page of the book is a MyST-Markdown notebook whose figures and tables are produced by code
in ``lfd``. This command executes the pages listed in ``book/_toc.yml`` (or the ones named on
the command line) headless, with the same kernel code as the book build, and writes each figure
as ``<out>/<page>/fig<NN>.png`` and each table (a displayed pandas DataFrame) as
``<out>/<page>/table<NN>.html``, numbered in the order the page shows them. Nothing is typed in:
the files are what the code computes now.
"""

from __future__ import annotations

import argparse
import base64
import os
import re
import sys
import time
from pathlib import Path

__all__ = ["toc_pages", "run_page", "figures_main"]


def toc_pages(book: Path) -> list[str]:
    """Page names (without ``.md``) in the order of ``_toc.yml`` (``root`` and ``file`` keys)."""
    text = (book / "_toc.yml").read_text()
    names = re.findall(r"^\s*(?:root|-\s*file)\s*:\s*(\S+)\s*$", text, flags=re.M)
    return [n for n in names if (book / f"{n}.md").exists()]


def _has_code(md: Path) -> bool:
    return "```{code-cell}" in md.read_text()


def run_page(book: Path, name: str, out: Path, timeout: int = 900) -> dict:
    """Execute one page; write its figures and tables under ``out/name``; return a summary."""
    import jupytext  # deferred: the book's packages, needed by `lfd figures` only
    import nbformat  # deferred: the book's packages, needed by `lfd figures` only
    from nbclient import NotebookClient  # deferred: the book's packages, for `lfd figures`

    md = book / f"{name}.md"
    nb = jupytext.read(md)
    t0 = time.perf_counter()
    client = NotebookClient(nb, timeout=timeout, kernel_name="python3",
                            resources={"metadata": {"path": str(book)}})  # fmt: skip
    client.execute()
    dest = out / name
    dest.mkdir(parents=True, exist_ok=True)
    n_fig = n_tab = 0
    for cell in nb.cells:
        if cell.cell_type != "code":
            continue
        for output in cell.get("outputs", []):
            data = output.get("data", {})
            if "image/png" in data:
                n_fig += 1
                (dest / f"fig{n_fig:02d}.png").write_bytes(base64.b64decode(data["image/png"]))
            elif "text/html" in data and "<table" in data["text/html"]:
                n_tab += 1
                (dest / f"table{n_tab:02d}.html").write_text(data["text/html"])
    nbformat.validate(nb)
    return {"page": name, "figures": n_fig, "tables": n_tab, "seconds": time.perf_counter() - t0}


def figures_main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="lfd figures", description=__doc__.splitlines()[0])
    ap.add_argument("pages", nargs="*", help="page names (default: every page of the book)")
    ap.add_argument("--book", default="book", help="the book's directory")
    ap.add_argument("--out", default="book/figures", help="where to write the files")
    a = ap.parse_args(argv)
    book = Path(a.book)
    if not (book / "_toc.yml").exists():
        raise FileNotFoundError(f"no book at {book} (missing _toc.yml)")
    pages = a.pages or [p for p in toc_pages(book) if _has_code(book / f"{p}.md")]
    unknown = [p for p in pages if not (book / f"{p}.md").exists()]
    if unknown:
        raise ValueError(f"no such page(s) in {book}: {', '.join(unknown)}")
    os.environ.setdefault("MUJOCO_GL", "egl")
    out = Path(a.out).resolve()
    for p in pages:
        s = run_page(book.resolve(), p, out)
        print(f"{s['page']:<28} {s['figures']:3d} figures {s['tables']:3d} tables "
              f"{s['seconds']:7.1f} s -> {out / p}")  # fmt: skip
    return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(figures_main())
