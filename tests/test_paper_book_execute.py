"""Pages executed into a build's jupyter-cache before the build, as myst-nb would cache them."""

from __future__ import annotations

import pytest
from jupyter_cache import get_cache

from lfd.paper import book_execute

FRONT = ("---\njupytext:\n  text_representation:\n    extension: .md\n    format_name: myst\n"
         "kernelspec:\n  display_name: Python 3\n  language: python\n  name: python3\n{extra}---\n")


def _page(body: str, extra: str = "") -> str:
    return FRONT.format(extra=extra) + body


@pytest.fixture
def book(tmp_path):
    """A book of an intro (executed on every build, never cached), a page and a text page."""
    book = tmp_path / "book"
    book.mkdir()
    (book / "_config.yml").write_text("execute:\n  timeout: 60\nparse:\n  myst_enable_extensions:"
                                      "\n    - colon_fence\n")
    (book / "_toc.yml").write_text("format: jb-book\nroot: intro\nparts:\n  - caption: P\n"
                                   "    chapters:\n      - file: a\n      - file: text\n")
    (book / "intro.md").write_text(_page("# I\n\n```{code-cell} ipython3\n1\n```\n",
                                         "mystnb:\n  execution_mode: force\n"))
    (book / "a.md").write_text(_page("# A\n\n:::{note}\nx\n:::\n\n```{code-cell} ipython3\n"
                                     "from pathlib import Path\nprint(Path.cwd().name)\n```\n"))
    (book / "text.md").write_text("# Text\n\nno code\n")
    return book


def test_pages_are_executed_into_the_cache_once(book, tmp_path):
    cache_dir = tmp_path / "cache"
    assert [p for p, _ in book_execute.pending(book, cache_dir)] == ["a"]
    done = book_execute.execute(book, cache_dir, jobs=2, log=lambda *_: None)
    assert set(done) == {"a"} and done["a"] > 0
    nb = book_execute.read_page(book / "a.md", ["colon_fence"])
    record = get_cache(str(cache_dir)).match_cache_notebook(nb)  # the key the build looks up
    assert record.data["execution_seconds"] == done["a"]
    _, merged = get_cache(str(cache_dir)).merge_match_into_notebook(nb)
    assert merged.cells[-1].outputs[0]["text"].strip() == "book"  # ran in the book's folder
    assert book_execute.pending(book, cache_dir) == []


def test_a_failing_page_fails(book, tmp_path):
    (book / "a.md").write_text(_page("# A\n\n```{code-cell} ipython3\n1 / 0\n```\n"))
    with pytest.raises(RuntimeError, match="a.md"):
        book_execute.execute(book, tmp_path / "cache", jobs=1, log=lambda *_: None)
    assert [p for p, _ in book_execute.pending(book, tmp_path / "cache")] == ["a"]
