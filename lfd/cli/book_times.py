"""Record how long each page of a build ran (:mod:`lfd.paper.book_times`).

Command line (the nox sessions ``book`` and ``book_classroom`` run it after their build)::

    python -m lfd.cli.book_times normal book/_build/.jupyter_cache
    python -m lfd.cli.book_times classroom book/_build_classroom/_build/.jupyter_cache

writes ``book/_times/<mode>.json`` and prints the pages and their seconds.
"""

from __future__ import annotations

import argparse
import json
import sys

from lfd.paper import book_times


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("mode", choices=book_times.MODES)
    ap.add_argument("cache_dir", help="the build's jupyter-cache (<build>/.jupyter_cache)")
    ap.add_argument("--book", default="book", help="the book's source folder")
    ap.add_argument("--out", default=None, help="JSON path (default book/_times/<mode>.json)")
    args = ap.parse_args(argv)
    path = book_times.record(args.mode, args.cache_dir, args.book, args.out)
    pages = json.loads(path.read_text())["pages"]
    for page, rec in pages.items():
        print(f"{page:<22} {rec['seconds']:8.1f} s")
    print(f"{len(pages)} pages, {sum(r['seconds'] for r in pages.values()):.0f} s in all -> {path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
