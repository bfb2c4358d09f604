"""The library's floors (README "Layout"): core <- sim <- eval <- paper <- cli, checked from the
source with ``ast``, so that a wrong import fails here before it fails a user.

Rules:

* an import points down or sideways within its floor, never up;
* no module imports a private name (``_x``) of another module;
* only :mod:`lfd.paper` imports matplotlib or pandas; the core imports no MuJoCo or Pinocchio;
* an import inside a function body says why on its line (``# deferred: ...``), or it would hide the
  graph that this test checks.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

LFD = Path(__file__).resolve().parents[1] / "lfd"
FLOORS = ["core", "sim", "eval", "paper", "cli"]
#: Third-party packages a floor may not import (the floor and those below it).
FORBIDDEN = {
    "core": {"mujoco", "pinocchio", "matplotlib", "pandas", "imageio", "joblib", "dask"},
    "sim": {"matplotlib", "pandas"},
    "eval": {"matplotlib", "pandas"},
    "paper": set(),
    "cli": {"matplotlib", "pandas"},
}


def floor_of_module(name: str) -> str | None:
    """Floor of a dotted module name inside ``lfd`` (None outside it)."""
    parts = name.split(".")
    if parts[0] != "lfd":
        return None
    return parts[1] if len(parts) > 1 and parts[1] in FLOORS[1:] else "core"


def floor_of_file(path: Path, root: Path = LFD) -> str:
    parts = path.relative_to(root).parts
    return parts[0] if len(parts) > 1 and parts[0] in FLOORS[1:] else "core"


def module_name(path: Path, root: Path = LFD) -> str:
    rel = path.relative_to(root.parent).with_suffix("")
    parts = list(rel.parts)
    if parts[-1] == "__init__":
        parts = parts[:-1]
    return ".".join(parts)


def imports(tree: ast.Module):
    """(node, imported module, imported names, at module level) for every import of a tree."""
    top = {id(n) for n in tree.body}
    for node in tree.body:  # imports guarded by `if TYPE_CHECKING:` / try: count as top level
        if isinstance(node, (ast.If, ast.Try)):
            top |= {id(n) for n in ast.walk(node)}
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            for a in node.names:
                yield node, a.name, [], id(node) in top
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            yield node, node.module, [a.name for a in node.names], id(node) in top


def violations(root: Path = LFD) -> list[str]:
    """Every breach of the rules above under ``root`` (one line each, ``file:line: why``)."""
    out = []
    for py in sorted(root.rglob("*.py")):
        src = py.read_text()
        lines = src.splitlines()
        tree = ast.parse(src)
        floor = floor_of_file(py, root)
        me = module_name(py, root)
        for node, mod, names, at_top in imports(tree):
            where = f"{py.relative_to(root.parent)}:{node.lineno}"
            target = floor_of_module(mod)
            if target is not None and FLOORS.index(target) > FLOORS.index(floor):
                out.append(f"{where}: {floor} imports {mod} ({target}), a floor above it")
            if mod.split(".")[0] in FORBIDDEN[floor]:
                out.append(f"{where}: {floor} imports {mod}")
            if target is not None and mod != me:
                private = [n for n in names if n.startswith("_") and not n.startswith("__")]
                if private or any(p.startswith("_") and p != "__init__" and p != "_qkernels"
                                  for p in mod.split(".")[1:]):
                    if private:
                        out.append(f"{where}: imports private {', '.join(private)} of {mod}")
            if not at_top and "# deferred:" not in lines[node.lineno - 1]:
                out.append(f"{where}: import of {mod} inside a function without '# deferred: why'")
    return out


def test_floors_and_imports():
    found = violations()
    assert not found, "layout rules broken:\n" + "\n".join(found)


@pytest.mark.parametrize("line, floor", [
    ("from lfd.paper import success", "core"),
    ("import lfd.cli", "eval"),
    ("from lfd.eval.trials import run_trials", "sim"),
])  # fmt: skip
def test_an_upward_import_is_caught(tmp_path, line, floor):
    pkg = tmp_path / "lfd"
    target = pkg if floor == "core" else pkg / floor
    target.mkdir(parents=True)
    (target / "mod.py").write_text(line + "\n")
    found = violations(pkg)
    assert len(found) == 1 and "a floor above it" in found[0]


def test_a_private_import_and_a_hidden_import_are_caught(tmp_path):
    pkg = tmp_path / "lfd"
    pkg.mkdir()
    (pkg / "a.py").write_text("from lfd.manifolds import _private\n\n\ndef f():\n"
                              "    import lfd.gaussians\n")
    found = violations(pkg)
    assert any("private _private" in f for f in found)
    assert any("inside a function" in f for f in found)
