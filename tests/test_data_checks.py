"""Data and models know their skill, implausible data is refused before any long computation, and
a skill file is validated in full at load, every error naming the user's file."""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import pytest

from lfd.demo import (
    PLAUSIBLE,
    Demo,
    DemoFormatError,
    ImplausibleDemoError,
    check_plausible,
    load_demos,
)
from lfd.io import FormatError
from lfd.skill import ForcefulSkill

DEMOS = Path(__file__).resolve().parents[1] / "data" / "demos"


@pytest.fixture(scope="module")
def demos():
    return load_demos(DEMOS / "insert_shaft", skill="insert_shaft")


@pytest.fixture(scope="module")
def skill_file(tmp_path_factory, demos):
    path = tmp_path_factory.mktemp("skill") / "insert_shaft.npz"
    ForcefulSkill.for_skill("insert_shaft").fit(demos).save(path)
    return path


def _copy(d: Demo, **changes) -> Demo:
    fields = dict(t=d.t, pose=d.pose, twist=d.twist, accel=d.accel, wrench=d.wrench,
                  parts=dict(d.parts), gripper=d.gripper, stage=d.stage, meta=dict(d.meta))
    fields.update(changes)
    return Demo(**fields)


def test_shipped_demonstrations_are_plausible():
    for skill_dir in sorted(p for p in DEMOS.iterdir() if p.is_dir()):
        for d in load_demos(skill_dir, skill=skill_dir.name):
            check_plausible(d)


def test_a_demonstration_of_another_skill_is_refused(tmp_path, demos):
    folder = tmp_path / "insert_shaft"
    shutil.copytree(DEMOS / "insert_shaft", folder)
    shutil.copy(DEMOS / "press_pcb" / "demo_000.npz", folder / "demo_009.npz")
    with pytest.raises(DemoFormatError, match=r"demo_009\.npz: a demonstration of 'press_pcb', "
                                              r"not of 'insert_shaft'"):
        load_demos(folder, skill="insert_shaft")
    with pytest.raises(ValueError, match="'insert_shaft', but this skill is 'press_pcb'"):
        ForcefulSkill.for_skill("press_pcb").fit(demos)


@pytest.mark.parametrize("change, quantity", [
    (lambda d: {"t": d.t * 1000.0}, "dt"),                       # time in ms
    (lambda d: {"pose": np.c_[d.pose[:, :3] * 1000.0, d.pose[:, 3:]]}, "reach"),  # mm
    (lambda d: {"wrench": d.wrench * 100.0}, "force"),
    (lambda d: {"t": np.linspace(0.0, 0.01, d.T)}, "dt"),        # 10 ms in all
])  # fmt: skip
def test_implausible_units_are_named_before_learning(demos, change, quantity):
    bad = _copy(demos[0], **change(demos[0]))
    with pytest.raises(ImplausibleDemoError, match=f"implausible {quantity} "):
        check_plausible(bad, "my.csv")
    with pytest.raises(ImplausibleDemoError, match=f"implausible {quantity} "):
        ForcefulSkill.for_skill("insert_shaft").fit([bad, demos[1]])


def test_plausible_ranges_are_ordered():
    for lo, hi in PLAUSIBLE.values():
        assert 0 <= lo < hi


def test_a_valid_skill_file_loads_unchanged(skill_file):
    a = ForcefulSkill.load(skill_file)
    assert a.skill == "insert_shaft"
    assert np.all(np.linalg.eigvalsh(a.K) > 0)


@pytest.mark.parametrize("corrupt, message", [
    (lambda s: s.K.__setitem__(2, np.nan), "array 'K' holds NaN or inf"),
    (lambda s: s.K.__setitem__(4, -np.eye(6)), "stiffness of component 4 is not positive"),
    (lambda s: s.K.__setitem__((1, 0, 1), 5.0), "stiffness of component 1 is not symmetric"),
    (lambda s: setattr(s, "duration", 0.0), "duration 0.0 s is not positive"),
])  # fmt: skip
def test_a_corrupt_skill_file_is_refused_naming_the_file(tmp_path, skill_file, corrupt, message):
    s = ForcefulSkill.load(skill_file)
    s.K = s.K.copy()
    corrupt(s)
    bad = tmp_path / "bad_skill.npz"
    s.save(bad)
    with pytest.raises(FormatError, match=rf"bad_skill\.npz: {message}"):
        ForcefulSkill.load(bad)


def test_an_error_in_the_nested_model_names_the_users_file(tmp_path, skill_file):
    from lfd.io import load_archive, save_archive

    arrays, meta = load_archive(skill_file, "lfd.skill", (1,))
    arrays["tphsmm_archive"] = arrays["tphsmm_archive"][:100]  # truncated inner archive
    user_meta = {k: v for k, v in meta.items()
                 if k not in ("format", "version", "lfd_version", "created")}
    bad = tmp_path / "truncated.npz"
    save_archive(bad, "lfd.skill", 1, arrays, user_meta)
    with pytest.raises(FormatError) as info:
        ForcefulSkill.load(bad)
    text = str(info.value)
    assert text.startswith(f"{bad}: its TP-HSMM: ") and "/tmp" not in text.replace(str(bad), "")


# --------------------------------------------------------------------------------------------
# lfd demos and lfd verify
# --------------------------------------------------------------------------------------------
def test_lfd_demos_refuses_an_existing_dataset_before_any_work(tmp_path, monkeypatch):
    import lfd.sim.teacher as teacher
    from lfd.cli import main

    monkeypatch.setattr(teacher, "demonstrate", lambda *a, **k: pytest.fail("simulated"))
    shutil.copytree(DEMOS, tmp_path / "demos")
    before = sorted(p.name for p in (tmp_path / "demos" / "insert_shaft").iterdir())
    monkeypatch.setenv("LFD_DEMO_ROOT", str(tmp_path / "demos"))
    assert main(["demos", "insert_shaft", "--n", "1", "--seed", "3", "--quiet"]) == 2
    assert sorted(p.name for p in (tmp_path / "demos" / "insert_shaft").iterdir()) == before


def test_lfd_demos_writes_under_LFD_DEMO_ROOT(tmp_path, monkeypatch):
    import lfd.sim.datasets as datasets
    from lfd.cli import main

    written = []
    monkeypatch.setattr(datasets, "generate_demos", lambda skill, n, seed, out, **kw:
                        (written.append(out), ([], {"kept": 0, "discarded": 0}))[1])
    monkeypatch.setattr("lfd.cli.data.generate_demos", datasets.generate_demos)
    monkeypatch.setenv("LFD_DEMO_ROOT", str(tmp_path / "mine"))
    assert main(["demos", "grasp_gear", "--quiet"]) == 0
    assert written == [tmp_path / "mine" / "grasp_gear"]


def test_lfd_verify(tmp_path, capsys):
    from lfd.cli import main

    assert main(["verify", str(DEMOS)]) == 0
    assert capsys.readouterr().out.strip().endswith(": ok")
    shutil.copytree(DEMOS, tmp_path / "demos")
    shutil.copy(DEMOS / "press_pcb" / "demo_000.npz",
                tmp_path / "demos" / "insert_shaft" / "demo_005.npz")
    (tmp_path / "demos" / "slide_peg" / "extra.csv").write_text("t,x\n0,1\n")
    assert main(["verify", str(tmp_path / "demos")]) == 1
    out = capsys.readouterr().out
    assert "demo_005.npz: a demonstration of 'press_pcb', not of 'insert_shaft'" in out
    assert "insert_shaft: demo_005.npz is not in the manifest" in out
    assert "slide_peg: extra.csv is not in the manifest" in out


@pytest.mark.parametrize("text", ["", "[]", "null", '{"format": "lfd.demos.manifest"}'])
def test_a_malformed_manifest_is_a_problem_not_a_crash(tmp_path, text):
    from lfd.sim.datasets import verify_manifest

    (tmp_path / "manifest.json").write_text(text)
    problems = verify_manifest(tmp_path)
    assert len(problems) == 1 and "manifest" in problems[0]
