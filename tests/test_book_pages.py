"""The book's pages are narrative plus short calls: the code lives in :mod:`lfd.paper`.

Checked on the MyST sources (``book/*.md``), without executing them:

* no code cell has more than :data:`MAX_CELL_LINES` lines of code (non-blank lines that are not
  cell options such as ``:tags:``);
* no page defines a function or a class (a page's logic is a tested function of its
  :mod:`lfd.paper` module);
* no page gives a module a one-letter alias (``import ... as X`` meant different modules on
  different pages);
* pages glue values through the one helper, :mod:`lfd.paper.glue`, not ``myst_nb.glue``.
"""

from __future__ import annotations

import ast
import re
from pathlib import Path

import pytest

BOOK = Path(__file__).resolve().parents[1] / "book"
PAGES = sorted(BOOK.glob("*.md"))
MAX_CELL_LINES = 25
FENCE = re.compile(r"^(`{3,}|~{3,})\{code-cell\}")


def code_cells(text: str) -> list[tuple[int, list[str]]]:
    """(line number of the fence, the cell's lines) of every ``{code-cell}`` of a MyST page."""
    cells, cur, fence, start = [], None, "", 0
    for i, line in enumerate(text.splitlines(), start=1):
        if cur is None:
            m = FENCE.match(line)
            if m:
                cur, fence, start = [], m.group(1), i
        elif line.strip() == fence:
            cells.append((start, cur))
            cur = None
        else:
            cur.append(line)
    return cells


def code_lines(cell: list[str]) -> int:
    """Lines of code of a cell: not blank, not a cell option (``:tags: ...``)."""
    return sum(1 for line in cell if line.strip() and not line.startswith(":"))


def source(cell: list[str]) -> str:
    """The cell's Python source (cell options and IPython magics dropped)."""
    return "\n".join(line for line in cell if not line.startswith((":", "%", "!")))


def test_code_cells_are_found():
    text = "a\n```{code-cell} ipython3\n:tags: [x]\nx = 1\n\ny = 2\n```\nb\n"
    [(line, cell)] = code_cells(text)
    assert line == 2 and code_lines(cell) == 2


def test_there_are_pages():
    assert len(PAGES) > 10


@pytest.mark.parametrize("page", PAGES, ids=lambda p: p.stem)
def test_cells_are_short(page):
    long = [f"{page.name}:{line}: {code_lines(cell)} lines"
            for line, cell in code_cells(page.read_text()) if code_lines(cell) > MAX_CELL_LINES]
    assert not long, f"cells over {MAX_CELL_LINES} lines (move the code to lfd.paper):\n" + (
        "\n".join(long))


@pytest.mark.parametrize("page", PAGES, ids=lambda p: p.stem)
def test_no_definitions_and_named_aliases(page):
    bad = []
    for line, cell in code_cells(page.read_text()):
        tree = ast.parse(source(cell), filename=f"{page.name}:{line}")
        for node in ast.walk(tree):
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef)):
                bad.append(f"{page.name}:{line}: defines {node.name}")
            elif isinstance(node, (ast.Import, ast.ImportFrom)):
                for alias in node.names:
                    if alias.asname is not None and len(alias.asname) == 1:
                        bad.append(f"{page.name}:{line}: one-letter alias {alias.asname}")
                if isinstance(node, ast.ImportFrom) and node.module == "myst_nb":
                    bad.append(f"{page.name}:{line}: glue through lfd.paper.glue")
    assert not bad, "\n".join(bad)
