"""The built-book checker: page discovery, the HTML scan, the local server and screenshots."""

from __future__ import annotations

import shutil
import urllib.request

import pytest

from lfd.cli import book_check as B

CLEAN = """<html><body><h1>Fig. 9</h1>
<div class="cell docutils container"><div class="cell_output docutils container">
<div class="output stream highlight-myst-ansi notranslate">
<pre>7 skills rendered, no Error here</pre>
</div><img alt="fig" src="_images/fig.png" /></div></div>
<img src="data:image/png;base64,AAAA" /></body></html>"""

BROKEN = """<html><body>
<div class="cell_output docutils container"><div class="output stream"><pre>
Traceback (most recent call last):
  File "x.py", line 1
ValueError: no camera 'top' in the model</pre></div></div>
<div class="cell_output docutils container">
<div class="output stderr highlight-myst-ansi"><pre>GLFWError: no display</pre></div></div>
<img src="_images/gone.png"><img src="https://example.com/x.png">
<div class="system-message">Unknown directive</div></body></html>"""


@pytest.fixture
def site(tmp_path):
    (tmp_path / "_images").mkdir()
    (tmp_path / "_images" / "fig.png").write_bytes(b"\x89PNG not really")
    (tmp_path / "_static").mkdir()
    (tmp_path / "_static" / "theme.html").write_text("<html></html>")
    (tmp_path / "genindex.html").write_text("<html></html>")
    (tmp_path / "clean.html").write_text(CLEAN)
    (tmp_path / "broken.html").write_text(BROKEN)
    return tmp_path


def test_find_pages(site):
    assert B.find_pages(site) == ["broken.html", "clean.html"]
    assert B.find_pages(site, ["clean"]) == ["clean.html"]
    with pytest.raises(FileNotFoundError):
        B.find_pages(site, ["nope"])


def test_clean_page_has_no_problem(site):
    assert B.check_pages(site, ["clean"]) == []


def test_broken_page_problems(site):
    found = {(p.kind, p.detail.split(" ")[0]) for p in B.check_pages(site, ["broken"])}
    kinds = {k for k, _ in found}
    assert {"error-output", "stderr-output", "missing-image", "remote-image"} <= kinds
    assert ("missing-image", "_images/gone.png") in found
    details = " ".join(str(p) for p in B.check_pages(site, ["broken"]))
    assert "Traceback" in details and "system-message" in details


def test_serve_on_loopback(site):
    with B.serve(site) as url:
        assert url.startswith("http://127.0.0.1:")
        with urllib.request.urlopen(url + "clean.html", timeout=5) as r:
            assert b"Fig. 9" in r.read()


def test_main_exit_status(site, capsys):
    assert B.main([str(site), "--pages", "clean", "--no-screenshots"]) == 0
    assert B.main([str(site), "--pages", "broken", "--no-screenshots"]) == 1
    assert "PROBLEM broken.html" in capsys.readouterr().out


@pytest.mark.slow
@pytest.mark.skipif(not any(shutil.which(c) for c in B.CHROMIUM_CANDIDATES),
                    reason="no Chromium")
def test_screenshot(site, tmp_path_factory):
    out = tmp_path_factory.mktemp("shots")
    paths = B.screenshot_pages(site, out, ["clean"], width=400, height=300, timeout=60)
    assert len(paths) == 1
    with open(paths[0], "rb") as fh:
        assert fh.read(8) == b"\x89PNG\r\n\x1a\n"
