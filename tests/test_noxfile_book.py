"""The book sessions' commands (noxfile ``_build_book``), read with a stand-in for nox."""

from __future__ import annotations

import importlib.util
import sys
import types
from pathlib import Path

import pytest

NOXFILE = Path(__file__).resolve().parents[1] / "noxfile.py"


class _Session:
    """Records what a nox session would run."""

    posargs: list[str] = []

    def __init__(self):
        self.calls = []

    def run(self, *args, env=None, **_):
        self.calls.append(("run", args))


@pytest.fixture
def noxfile(monkeypatch):
    nox = types.ModuleType("nox")
    nox.options = types.SimpleNamespace()
    nox.session = lambda *a, **k: (a[0] if a and callable(a[0]) else (lambda f: f))
    nox.Session = _Session
    monkeypatch.setitem(sys.modules, "nox", nox)
    spec = importlib.util.spec_from_file_location("noxfile_under_test", NOXFILE)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    monkeypatch.setattr(module.os, "utime", lambda path: None)
    return module


def _commands(noxfile, mode):
    session = _Session()
    noxfile._build_book(session, mode)
    return [args for _, args in session.calls]


BUILD = ("jupyter-book", "build", "book", "-W", "-n", "--keep-going", "--path-output")


def test_the_reference_build_executes_inside_jupyter_book_and_builds_twice(noxfile):
    cache = "book/_build/.jupyter_cache"
    assert _commands(noxfile, "normal") == [
        (*BUILD, "book"),
        ("python", "-m", "lfd.cli.book_times", "normal", cache),
        (*BUILD, "book"),
    ]


def test_classroom_mode_executes_first_and_builds_once(noxfile):
    out = "book/_build/classroom"
    cache = f"{out}/_build/.jupyter_cache"
    assert _commands(noxfile, "classroom") == [
        ("python", "-m", "lfd.cli.book_execute", cache),
        ("python", "-m", "lfd.cli.book_times", "classroom", cache),
        (*BUILD, out),
    ]
