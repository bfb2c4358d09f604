"""Page run times read from a build's jupyter-cache, written per mode and tabulated."""

from __future__ import annotations

import json

import nbformat
import numpy as np
import pytest
from jupyter_cache import get_cache
from jupyter_cache.base import CacheBundleIn

from lfd.paper import book_times


def _executed(source: str) -> nbformat.NotebookNode:
    nb = nbformat.v4.new_notebook()
    cell = nbformat.v4.new_code_cell(source)
    cell.execution_count = 1
    nb.cells = [cell]
    nb.metadata["kernelspec"] = {"name": "python3", "display_name": "Python 3",
                                 "language": "python"}
    return nb


@pytest.fixture
def build(tmp_path):
    """A book folder with three pages, two of them executed into a cache (one twice)."""
    book = tmp_path / "book"
    book.mkdir()
    for page in ("intro", "a", "b"):
        (book / f"{page}.md").write_text(f"# {page}\n")
    (book / "_toc.yml").write_text("format: jb-book\nroot: intro\nparts:\n  - caption: P\n"
                                   "    chapters:\n      - file: a\n      - file: b.md\n")
    cache = get_cache(str(tmp_path / "cache"))
    for page, code, seconds in (("a", "x = 1", 5.0), ("b", "y = 2", 2.5), ("a", "x = 3", 7.25)):
        cache.cache_notebook_bundle(CacheBundleIn(_executed(code), str(book / f"{page}.md"),
                                                  data={"execution_seconds": seconds}))
    return book, tmp_path / "cache"


def test_toc_pages(build):
    book, _ = build
    assert book_times.toc_pages(book / "_toc.yml") == ["intro", "a", "b"]


def test_page_times_take_the_latest_record(build):
    book, cache = build
    times = book_times.page_times(cache, book)
    assert {p: t["seconds"] for p, t in times.items()} == {"a": 7.25, "b": 2.5}


def test_record_and_table(build):
    book, cache = build
    path = book_times.record("classroom", cache, book)
    assert path == book / "_times" / "classroom.json"
    doc = json.loads(path.read_text())
    assert doc["mode"] == "classroom" and set(doc["pages"]) == {"a", "b"}
    table = book_times.times_table(["a", "b"], book / "_times")
    assert table.loc["a", "classroom [s]"] == 7.25
    assert np.isnan(table.loc["a", "normal [s]"])  # that build never ran
    assert table.loc["total", "classroom [s]"] == 9.75
    assert table.attrs["recorded"]["normal"] is None
    note = book_times.times_note(table)
    assert "normal build has not been recorded" in note and "0.2 min" in note


def test_record_refuses_an_unknown_mode_or_an_empty_cache(build, tmp_path):
    book, cache = build
    with pytest.raises(ValueError, match="mode"):
        book_times.record("fast", cache, book)
    with pytest.raises(FileNotFoundError):
        book_times.record("normal", tmp_path / "empty_cache", book)
