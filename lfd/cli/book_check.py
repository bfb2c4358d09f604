"""Check the built HTML book as a reader would see it: screenshots and a scan for broken output.

* :func:`screenshot_pages` serves the built HTML (``book/_build/html``) on 127.0.0.1 at a free
  port, in a background thread, and takes a headless Chromium screenshot of each page (one
  browser process per page, each with a time limit); returns the PNG paths.
* :func:`check_pages` scans each page's HTML for what must not be in a published page: error
  outputs of executed cells (tracebacks, ``...Error:`` lines or stderr in cell outputs), Sphinx
  / docutils error messages rendered into the page, and ``<img>`` whose file does not exist
  (or that points to the network: the book must read offline).

Command line (the ``book`` nox session runs it after the build)::

    python -m lfd.cli.book_check book/_build/html --out /tmp/shots \
        [--pages fig1_skills fig4_workcell]

prints one line per problem and per screenshot; exit status 1 if a page has a problem or a
screenshot failed.
"""

from __future__ import annotations

import argparse
import functools
import http.server
import os
import re
import shutil
import subprocess
import sys
import tempfile
import threading
import time
import urllib.parse
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass
from html.parser import HTMLParser
from pathlib import Path

__all__ = ["screenshot_pages", "check_pages", "find_pages", "find_chromium", "serve", "Problem",
           "main"]

#: Pages of a Sphinx build that are not chapters of the book.
SKIP_PAGES = ("genindex.html", "search.html", "py-modindex.html")
CHROMIUM_CANDIDATES = ("chromium", "chromium-browser", "google-chrome", "google-chrome-stable")
CHROMIUM_FLAGS = (
    "--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
    "--disable-background-networking", "--disable-component-update", "--disable-sync",
    "--hide-scrollbars", "--mute-audio",
)


# ------------------------------------------------------------------------------------------
# Pages and the local server
# ------------------------------------------------------------------------------------------
def find_pages(html_dir: str | os.PathLike, pages: Sequence[str] | None = None) -> list[str]:
    """Relative paths of the pages to check: ``pages`` (names with or without ``.html``,
    relative to ``html_dir``) or every ``*.html`` of the build except Sphinx's index/search
    pages and files under ``_``-prefixed folders (``_static``, ``_sources``, ...)."""
    root = Path(html_dir)
    if not root.is_dir():
        raise FileNotFoundError(f"no built HTML at {root}")
    if pages:
        out = []
        for p in pages:
            rel = p if p.endswith(".html") else f"{p}.html"
            if not (root / rel).is_file():
                raise FileNotFoundError(f"page {rel} is not in {root}")
            out.append(rel)
        return out
    found = []
    for path in sorted(root.rglob("*.html")):
        rel = path.relative_to(root)
        if any(part.startswith("_") for part in rel.parts[:-1]) or rel.name in SKIP_PAGES:
            continue
        found.append(rel.as_posix())
    return found


class _QuietHandler(http.server.SimpleHTTPRequestHandler):
    def log_message(self, format, *args):  # noqa: A002 - the base class's signature
        pass


@contextmanager
def serve(html_dir: str | os.PathLike) -> Iterator[str]:
    """Serve ``html_dir`` on 127.0.0.1 at a free port (chosen by the OS) while the context is
    open; yields the base URL (``http://127.0.0.1:PORT/``)."""
    handler = functools.partial(_QuietHandler, directory=str(html_dir))
    server = http.server.ThreadingHTTPServer(("127.0.0.1", 0), handler)
    server.daemon_threads = True
    thread = threading.Thread(target=server.serve_forever, kwargs={"poll_interval": 0.1},
                              daemon=True)
    thread.start()
    try:
        yield f"http://127.0.0.1:{server.server_address[1]}/"
    finally:
        server.shutdown()
        server.server_close()
        thread.join(timeout=5)


def find_chromium(explicit: str | None = None) -> str:
    """Path of a Chromium/Chrome executable: ``explicit``, ``$CHROMIUM``, or the first of
    :data:`CHROMIUM_CANDIDATES` on ``PATH`` (``/usr/bin/chromium`` here)."""
    for cand in (explicit, os.environ.get("CHROMIUM"), *CHROMIUM_CANDIDATES):
        if not cand:
            continue
        path = shutil.which(cand) or (cand if os.path.isfile(cand) else None)
        if path:
            return path
    raise FileNotFoundError("no Chromium found (install it or set $CHROMIUM)")


# ------------------------------------------------------------------------------------------
# Screenshots
# ------------------------------------------------------------------------------------------
def _shot_name(rel: str) -> str:
    return rel[:-5].replace("/", "__") + ".png"


def screenshot_pages(html_dir: str | os.PathLike, out_dir: str | os.PathLike,
                     pages: Sequence[str] | None = None, *, width: int = 1280,
                     height: int = 2400, timeout: float = 90.0, settle_ms: int = 4000,
                     chromium: str | None = None) -> list[str]:
    """Screenshot each page of the built book with headless Chromium; returns the PNG paths.

    ``pages``: see :func:`find_pages` (default: all chapters). The window is ``width`` x
    ``height`` pixels (Chromium captures the window, so a taller window shows more of a long
    page); ``settle_ms`` of virtual time lets scripts (MathJax, the theme) finish before the
    capture; each browser run is killed after ``timeout`` seconds. Raises ``RuntimeError`` if
    a screenshot could not be taken.
    """
    exe = find_chromium(chromium)
    rels = find_pages(html_dir, pages)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    paths = []
    with serve(html_dir) as base:
        for rel in rels:
            png = out / _shot_name(rel)
            if png.exists():
                png.unlink()
            with tempfile.TemporaryDirectory(prefix="lfd-chromium-",
                                             ignore_cleanup_errors=True) as profile:
                cmd = [exe, *CHROMIUM_FLAGS, f"--user-data-dir={profile}",
                       f"--window-size={width},{height}", f"--virtual-time-budget={settle_ms}",
                       f"--screenshot={png}", base + urllib.parse.quote(rel)]
                try:
                    proc = subprocess.run(cmd, capture_output=True, timeout=timeout, check=False)
                except subprocess.TimeoutExpired as e:
                    raise RuntimeError(f"chromium timed out after {timeout:.0f} s on {rel}") from e
            if not png.is_file() or png.stat().st_size == 0:
                err = proc.stderr.decode(errors="replace").strip().splitlines()[-3:]
                raise RuntimeError(f"no screenshot of {rel} (exit {proc.returncode}): "
                                   + " | ".join(err))
            paths.append(str(png))
    return paths


# ------------------------------------------------------------------------------------------
# HTML checks
# ------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class Problem:
    """Something wrong in a built page."""

    page: str
    kind: str  #: "error-output", "stderr-output", "sphinx-error", "missing-image", "remote-image"
    detail: str

    def __str__(self) -> str:
        return f"{self.page}: {self.kind}: {self.detail}"


#: Error lines as Python prints them (``ValueError: ...``, ``Traceback (most recent ...``).
_ERROR_LINE = re.compile(r"(Traceback \(most recent call last\)|^\s*\w*(Error|Exception)\b:)",
                         re.MULTILINE)
_ERROR_CLASSES = ("traceback", "system-message", "problematic", "highlight-ipythontb")
_STDERR_CLASSES = ("stderr",)


class _PageScanner(HTMLParser):
    """Collects image sources, classes of elements, and the text inside cell outputs."""

    _VOID = {"area", "base", "br", "col", "embed", "hr", "img", "input", "link", "meta",
             "param", "source", "track", "wbr"}

    def __init__(self):
        super().__init__(convert_charrefs=True)
        self.images: list[str] = []
        self.flagged: list[tuple[str, str]] = []  # (kind, class string)
        self.outputs: list[str] = []  # text of each cell output
        self._stack: list[bool] = []  # per open element: starts a cell output?
        self._depth_output = 0
        self._buf: list[str] = []

    def handle_starttag(self, tag, attrs):
        a = dict(attrs)
        cls = a.get("class") or ""
        classes = cls.split()
        if tag in ("img", "source") and (a.get("src") or a.get("srcset")):
            self.images.append(a.get("src") or a["srcset"].split()[0])
        if any(c in _ERROR_CLASSES for c in classes):
            self.flagged.append(("error-output", cls))
        elif any(c in _STDERR_CLASSES for c in classes) and "output" in classes:
            self.flagged.append(("stderr-output", cls))
        if tag in self._VOID:
            return
        starts = "cell_output" in classes
        if starts:
            if self._depth_output == 0:
                self._buf = []
            self._depth_output += 1
        self._stack.append(starts)

    def handle_endtag(self, tag):
        if tag in self._VOID or not self._stack:
            return
        if self._stack.pop():
            self._depth_output -= 1
            if self._depth_output == 0:
                self.outputs.append("".join(self._buf))

    def handle_data(self, data):
        if self._depth_output:
            self._buf.append(data)


def _image_problem(page: Path, root: Path, src: str) -> Problem | None:
    rel = page.relative_to(root).as_posix()
    if src.startswith("data:"):
        return None
    parsed = urllib.parse.urlsplit(src)
    if parsed.scheme in ("http", "https") or src.startswith("//"):
        return Problem(rel, "remote-image", src)
    if parsed.scheme:
        return Problem(rel, "missing-image", f"unsupported URL {src}")
    path = urllib.parse.unquote(parsed.path)
    target = (root / path.lstrip("/")) if path.startswith("/") else (page.parent / path)
    try:
        target.resolve().relative_to(root.resolve())
    except ValueError:
        return Problem(rel, "missing-image", f"{src} points outside the build")
    if not target.is_file() or target.stat().st_size == 0:
        return Problem(rel, "missing-image", src)
    return None


def check_pages(html_dir: str | os.PathLike, pages: Sequence[str] | None = None) -> list[Problem]:
    """Problems of the built pages (see the module docstring); an empty list means clean."""
    root = Path(html_dir)
    problems: list[Problem] = []
    for rel in find_pages(root, pages):
        page = root / rel
        scanner = _PageScanner()
        scanner.feed(page.read_text(encoding="utf-8", errors="replace"))
        scanner.close()
        for kind, cls in scanner.flagged:
            problems.append(Problem(rel, kind, f'element with class "{cls}"'))
        for text in scanner.outputs:
            m = _ERROR_LINE.search(text)
            if m:
                line = text[m.start():].strip().splitlines()[0][:160]
                problems.append(Problem(rel, "error-output", line))
        for src in scanner.images:
            p = _image_problem(page, root, src)
            if p is not None:
                problems.append(p)
    return problems


# ------------------------------------------------------------------------------------------
# Command line
# ------------------------------------------------------------------------------------------
def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m lfd.cli.book_check", description=__doc__.split(
        "\n\n")[0], formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("html_dir", help="the built HTML, e.g. book/_build/html")
    ap.add_argument("--out", default=None,
                    help="folder for the screenshots (default: a new temporary folder)")
    ap.add_argument("--pages", nargs="*", default=None,
                    help="pages to check (default: every chapter), e.g. fig1_skills")
    ap.add_argument("--width", type=int, default=1280)
    ap.add_argument("--height", type=int, default=2400)
    ap.add_argument("--timeout", type=float, default=90.0, help="per page [s]")
    ap.add_argument("--no-screenshots", action="store_true", help="only check the HTML")
    args = ap.parse_args(argv)

    t0 = time.perf_counter()
    problems = check_pages(args.html_dir, args.pages)
    for p in problems:
        print(f"PROBLEM {p}")
    n_pages = len(find_pages(args.html_dir, args.pages))
    status = 1 if problems else 0
    if not args.no_screenshots:
        out = args.out or tempfile.mkdtemp(prefix="lfd-shots-")
        try:
            for path in screenshot_pages(args.html_dir, out, args.pages, width=args.width,
                                         height=args.height, timeout=args.timeout):
                print(f"screenshot {path}")
        except (RuntimeError, FileNotFoundError) as e:
            print(f"PROBLEM screenshots: {e}")
            status = 1
    print(f"{n_pages} page(s), {len(problems)} problem(s), {time.perf_counter() - t0:.1f} s")
    return status


if __name__ == "__main__":
    sys.exit(main())
