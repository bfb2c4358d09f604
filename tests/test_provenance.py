"""lfd.provenance: package versions without importing MuJoCo, the git commit, the source digest."""

from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from lfd import provenance


def test_versions_keys_and_subset():
    v = provenance.versions()
    assert list(v) == ["lfd", "mujoco", "numpy", "scipy", "pin", "python"]
    import numpy

    assert v["numpy"] == numpy.__version__
    assert list(provenance.versions(("lfd", "pin", "numpy"))) == ["lfd", "pin", "numpy"]
    with pytest.raises(ValueError, match="unknown names"):
        provenance.versions(("pandas",))


def test_the_core_module_imports_no_mujoco():
    code = ("import sys, lfd.provenance as p; p.versions(); p.source_hash(); "
            "print('mujoco' in sys.modules, 'pinocchio' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True, cwd=Path(provenance.__file__).parents[1])
    assert out.stdout.split() == ["False", "False"]


def test_git_commit_is_head_or_empty(tmp_path, monkeypatch):
    root = provenance.PACKAGE_DIR.parent
    head = subprocess.run(["git", "rev-parse", "HEAD"], cwd=root, capture_output=True, text=True)
    expected = head.stdout.strip() if head.returncode == 0 else ""
    assert provenance.git_commit() == expected
    copy = tmp_path / "lfd"  # a copy outside any git checkout
    copy.mkdir()
    monkeypatch.setattr(provenance, "PACKAGE_DIR", copy)
    assert provenance.git_commit() == ""


def test_source_hash_changes_exactly_with_the_code(tmp_path, monkeypatch):
    copy = tmp_path / "lfd"
    shutil.copytree(provenance.PACKAGE_DIR, copy,
                    ignore=shutil.ignore_patterns("__pycache__", "*.pyc"))
    h0 = provenance.source_hash()
    monkeypatch.setattr(provenance, "PACKAGE_DIR", copy)
    assert provenance.source_hash() == h0  # same sources, elsewhere
    (copy / "notes.txt").write_text("not code")
    assert provenance.source_hash() == h0
    f = copy / "paths.py"
    f.write_text(f.read_text() + "\n")
    h1 = provenance.source_hash()
    assert h1 != h0
    f.rename(copy / "paths2.py")  # the same bytes under another name
    assert provenance.source_hash() not in (h0, h1)
