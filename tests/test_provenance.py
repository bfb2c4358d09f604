"""lfd.provenance: package versions without importing MuJoCo, the git commit, the hashes of what
can change a result (code and demonstrations), the block every stored result carries."""

from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from lfd import provenance

DEMOS = Path(__file__).resolve().parents[1] / "data" / "demos"


def test_versions_keys_and_subset():
    v = provenance.versions()
    assert list(v) == ["lfd", "mujoco", "numpy", "scipy", "pin", "python"]
    import numpy

    assert v["numpy"] == numpy.__version__
    assert list(provenance.versions(("lfd", "pin", "numpy"))) == ["lfd", "pin", "numpy"]
    with pytest.raises(ValueError, match="unknown names"):
        provenance.versions(("pandas",))


def test_the_core_module_imports_no_mujoco():
    code = ("import sys, lfd.provenance as p; p.versions(); p.code_hash(); "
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


def copy_package(tmp_path, monkeypatch) -> Path:
    """A copy of the lfd package (no caches) that lfd.provenance hashes from now on."""
    copy = tmp_path / "lfd"
    shutil.copytree(provenance.PACKAGE_DIR, copy,
                    ignore=shutil.ignore_patterns("__pycache__", "*.pyc"))
    monkeypatch.setattr(provenance, "PACKAGE_DIR", copy)
    return copy


def test_code_hash_changes_exactly_with_the_sources_of_results(tmp_path, monkeypatch):
    h0 = provenance.code_hash()
    copy = copy_package(tmp_path, monkeypatch)
    assert provenance.code_hash() == h0  # same sources, elsewhere
    # what changes no number: the pages, the CLI, this module, a note outside the trees
    for f in ("paper/glue.py", "cli/sweep.py", "provenance.py", "__main__.py"):
        (copy / f).write_text((copy / f).read_text() + "\n# a comment\n")
    (copy / "notes.txt").write_text("not code")
    assert provenance.code_hash() == h0
    # what can: the core, the simulation (any file, a scene asset too), the evaluation
    hashes = {h0}
    for f in ("gaussians.py", "sim/tasks/params.py", "eval/trials.py"):
        (copy / f).write_text((copy / f).read_text() + "\n")
        hashes.add(provenance.code_hash())
    (copy / "sim" / "scene.xml").write_text("<mujoco/>")
    hashes.add(provenance.code_hash())
    (copy / "paths.py").rename(copy / "paths2.py")  # the same bytes under another name
    hashes.add(provenance.code_hash())
    assert len(hashes) == 6
    assert "sim/scene.xml" in provenance.result_sources()
    assert not any(n.startswith(("paper/", "cli/")) for n in provenance.result_sources())


def test_demos_hash_follows_the_content_of_the_files(tmp_path):
    root = tmp_path / "demos"
    shutil.copytree(DEMOS, root)
    h0 = provenance.demos_hash(root)
    assert h0 == provenance.demos_hash(DEMOS)
    (root / "manifest.json").write_text("{}")  # bookkeeping, not what is learned
    assert provenance.demos_hash(root) == h0
    demo = sorted((root / "insert_shaft").glob("*.npz"))[0]
    demo.rename(demo.with_name("demo_900.npz"))
    h1 = provenance.demos_hash(root)
    (root / "insert_shaft" / "mine.csv").write_text("t,x\n0,1\n")  # load_demos reads CSV too
    h2 = provenance.demos_hash(root)
    assert len({h0, h1, h2, provenance.demos_hash(tmp_path / "none")}) == 4


def test_results_hash_combines_code_and_demos(tmp_path):
    code, demos = provenance.code_hash(), provenance.demos_hash(DEMOS)
    h = provenance.results_hash(DEMOS)
    assert h == provenance.results_hash(code=code, demos=demos) and len(h) == 64
    assert provenance.results_hash(code=code, demos="0" * 64) != h
    assert provenance.results_hash(code="0" * 64, demos=demos) != h


def test_stamp_records_the_block_of_every_stored_result(monkeypatch):
    monkeypatch.setenv("LFD_DEMO_ROOT", str(DEMOS))
    b = provenance.stamp(12345, "2026-12-22")
    assert list(b) == ["commit", "dirty", "results_hash", "code_hash", "demos_hash",
                       "versions", "created", "seed", "seed_drawn", "tuning"]
    assert b["results_hash"] == provenance.results_hash()
    assert b["seed"] == 12345 and b["seed_drawn"] == "2026-12-22" and b["tuning"] is False
    assert b["created"].endswith("+00:00") and b["versions"] == provenance.versions()
    assert b["commit"] == provenance.git_commit() and b["dirty"] in (True, False, None)
    t = provenance.stamp(0)
    assert t["tuning"] is True and t["seed_drawn"] is None


@pytest.mark.parametrize("seed, drawn, message", [
    (0, "2026-12-22", "base seed 0 is a tuning seed"),
    (2021, "2026-12-22", "tuning seed"),
    (5, "22/12/2026", "YYYY-MM-DD"),
    (5, "2026-1-2", "YYYY-MM-DD"),
    (5, "2999-01-01", "in the future"),
])
def test_a_reported_seed_is_fresh_and_dated(seed, drawn, message):
    with pytest.raises(ValueError, match=message):
        provenance.check_seed_drawn(seed, drawn)
    with pytest.raises(ValueError, match=message):
        provenance.stamp(seed, drawn)


def test_git_dirty_sees_the_result_paths_only(tmp_path, monkeypatch):
    root = provenance.PACKAGE_DIR.parent
    if not provenance.git_commit():
        assert provenance.git_dirty() is None
        return
    status = subprocess.run(["git", "status", "--porcelain", "--", "lfd/sim", "lfd/eval",
                             ":(glob)lfd/*.py", ":(exclude)lfd/provenance.py",
                             ":(exclude)lfd/__main__.py", "data/demos"],
                            cwd=root, capture_output=True, text=True, check=True)
    assert provenance.git_dirty(root / "data" / "demos") is bool(status.stdout.strip())
    copy_package(tmp_path, monkeypatch)
    assert provenance.git_dirty() is None  # not in a checkout of its own
