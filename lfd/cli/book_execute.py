"""Execute the book's pages into a build's jupyter-cache, several at a time
(:mod:`lfd.paper.book_execute`).

Command line (``nox -s book_classroom`` runs it before its one jupyter-book pass)::

    python -m lfd.cli.book_execute book/_build/classroom/_build/.jupyter_cache --jobs 2

executes every page whose current code is not in that cache and prints each page's seconds;
exits non-zero if a page fails.
"""

from __future__ import annotations

import argparse
import sys

from lfd.paper import book_execute


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("cache_dir", help="the build's jupyter-cache (<build>/_build/.jupyter_cache)")
    ap.add_argument("--book", default="book", help="the book's source folder")
    ap.add_argument("--jobs", type=int, default=None, help="pages at a time (default: CPUs)")
    args = ap.parse_args(argv)
    try:
        done = book_execute.execute(args.book, args.cache_dir, args.jobs)
    except RuntimeError as err:
        print(err, file=sys.stderr)
        return 1
    print(f"{len(done)} page(s) executed, {sum(done.values()):.0f} s of execution in all, "
          f"{book_execute.children_cpu_seconds():.0f} s of CPU (user + system)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
