"""Tests of the command lines ``lfd learn`` and ``lfd run`` (lfd.cli.skill, wired in lfd.cli)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from lfd.cli.skill import learn_main, run_main
from lfd.execution import ExecutionTrace
from lfd.sim.disturbances import DISTURBANCES, make_disturbance
from lfd.skill import ForcefulSkill


def _last_json(capsys) -> tuple[str, dict]:
    out = capsys.readouterr().out
    return out, json.loads(out.strip().splitlines()[-1])


def test_learn_prints_times_and_the_stiffness_per_stage(capsys, tmp_path):
    assert learn_main(["insert_shaft", "--json", "--out", str(tmp_path / "s.npz")]) == 0
    out, js = _last_json(capsys)
    assert "learning time: attractor model" in out and "rel. error" in out
    assert js["skill"] == "insert_shaft" and js["n_demos"] == 2 and js["n_components"] == 23
    assert set(js["learn_times"]) >= {"attractor_s", "stiffness_s", "total_s"}
    stages = {s["stage"]: s for s in js["stages"]}
    assert set(stages) == {"approach", "wiggle", "push"}
    for s in stages.values():  # learned vs the teacher's true stiffness, per block
        assert len(s["eig_trans_learned"]) == len(s["eig_trans_true"]) == 3
        assert np.isfinite(s["rel_err_trans"]) and np.isfinite(s["rel_err_rot"])
    back = ForcefulSkill.load(tmp_path / "s.npz")
    assert back.n_components == 23


def test_learn_rejects_an_unknown_skill():
    with pytest.raises(ValueError, match="unknown skill 'juggle'"):
        learn_main(["juggle"])


@pytest.mark.sim
def test_run_ours_with_a_trace_and_a_disturbance(capsys, tmp_path):
    path = tmp_path / "trace.npz"
    code = run_main(["pick_shaft", "--method", "ours", "--seed", "4", "--trace", str(path),
                     "--disturb", "push-x", "--json"])
    out, js = _last_json(capsys)
    assert code == (0 if js["success"] else 1)
    assert js["disturbance"] == "push-x" and js["method"] == "ours" and js["seed"] == 4
    assert "re-plans:" in out and js["method_out"]["replan"]["n"] > 50
    tr = ExecutionTrace.load(path)
    assert tr.meta["disturbance"] == "push-x" and tr.meta["success"] == js["success"]
    assert tr.samples["anchor_pose"].shape == tr.samples["ref_pose"].shape


@pytest.mark.sim
def test_run_a_baseline(capsys):
    assert run_main(["insert_shaft", "--method", "manual", "--seed", "2", "--json"]) == 0
    _, js = _last_json(capsys)
    assert js["success"] and js["reason"] == "success"


def test_run_rejects_unknown_names():
    with pytest.raises(ValueError, match="unknown method 'magic'"):
        run_main(["insert_shaft", "--method", "magic"])
    with pytest.raises(ValueError, match="unknown disturbance"):
        make_disturbance("earthquake", None)
    assert {"push-x", "force-z"} <= set(DISTURBANCES)
