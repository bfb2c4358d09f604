"""lfd.cli.bench: the benchmark figures of issue 5 (learn_s, replan_exec_ms), targets and errors.

Fast: the slow parts (learning the largest skill, executing scenes) are monkeypatched or run on
the smallest skill; the timings themselves are never asserted (performance is measured by
``lfd bench``, never asserted).
"""

from __future__ import annotations

import json

import numpy as np
import pytest

import lfd.cli.bench as bench
from lfd.eval.baselines import demo_root
from lfd.execution import ExecutionTrace

pytestmark = pytest.mark.skipif(not (demo_root() / "pick_shaft").is_dir(),
                                reason="the shipped demonstrations (data/demos) are missing")


def test_largest_skill_is_the_most_components_times_samples():
    from lfd.skill import TABLE_I

    skill, sizes = bench.largest_skill()
    assert sizes and set(sizes) <= set(TABLE_I)
    assert skill == max(sizes, key=lambda s: sizes[s]["size"])
    for s in sizes.values():
        assert s["size"] == s["components"] * s["samples"] and s["demos"] >= 1


def test_largest_skill_without_demos_is_a_clear_error(tmp_path):
    with pytest.raises(FileNotFoundError, match="no demonstrations of any Table I skill"):
        bench.largest_skill(tmp_path)


def test_benchmark_learning_reports_a_real_fit():
    res = bench.benchmark_learning("pick_shaft", repeats=1)
    assert res["learn_skill"] == "pick_shaft" and res["learn_repeats"] == 1
    for key in ("learn_s", "learn_cpu_s", "learn_attractor_s", "learn_stiffness_s"):
        assert isinstance(res[key], float) and res[key] > 0
    assert res["learn_attractor_s"] + res["learn_stiffness_s"] <= res["learn_s"] * 1.001
    assert res["learn_size"]["components"] == 7 and res["learn_em_iterations"] >= 1
    json.dumps(res)  # storable


def test_benchmark_learning_bad_input(tmp_path):
    with pytest.raises(ValueError, match="unknown skill"):
        bench.benchmark_learning("juggle")
    with pytest.raises(ValueError, match="repeats"):
        bench.benchmark_learning("pick_shaft", repeats=0)
    with pytest.raises(FileNotFoundError, match="no demonstrations of 'pick_shaft'"):
        bench.benchmark_learning("pick_shaft", root=tmp_path)


class _FakeTask:
    def __init__(self, skill, seed):
        self.name, self.seed = skill, seed

    def run(self):
        pass

    def check(self):
        return self.name != "slide_peg", "ok" if self.name != "slide_peg" else "not_attached", {}


def _fake_run(times):
    def run(method, task):
        tr = ExecutionTrace()
        tr.replans = {"replan_ms": np.asarray(times[task.name], dtype=float)}
        return {}, tr

    return run


def test_replan_exec_pools_the_runs_and_excludes_the_initial_synthesis(monkeypatch):

    times = {"insert_shaft": [100.0, 0.4, 0.5, 0.6], "slide_peg": [50.0, 0.7, 2.0]}
    monkeypatch.setattr(bench, "make", _FakeTask)
    monkeypatch.setattr(bench, "run_skill_method", _fake_run(times))
    res = bench.benchmark_replan_exec(["insert_shaft", "slide_peg"], seed=9)
    assert res["replan_exec_n"] == 5
    assert res["replan_exec_ms"] == pytest.approx(0.6)  # median of 0.4 0.5 0.6 0.7 2.0
    assert res["replan_exec_max_ms"] == pytest.approx(2.0)
    assert res["replan_exec_seed"] == 9 and res["replan_exec_method"] == "ours"
    runs = res["replan_exec_runs"]
    assert runs["insert_shaft"]["initial_ms"] == 100.0 and runs["insert_shaft"]["n"] == 3
    assert runs["slide_peg"]["success"] is False and runs["slide_peg"]["reason"] == "not_attached"
    json.dumps(res)


def test_replan_exec_errors(monkeypatch):

    with pytest.raises(ValueError, match="unknown skill"):
        bench.benchmark_replan_exec(["juggle"])
    with pytest.raises(ValueError, match="unknown method"):
        bench.benchmark_replan_exec(["slide_peg"], method="oracle")
    with pytest.raises(ValueError, match="no skills"):
        bench.benchmark_replan_exec([])
    monkeypatch.setattr(bench, "make", _FakeTask)
    monkeypatch.setattr(bench, "run_skill_method", _fake_run({"slide_peg": [3.0]}))
    with pytest.raises(RuntimeError, match="made no re-plan"):
        bench.benchmark_replan_exec(["slide_peg"])


def test_trial_walls_time_every_applicable_method_after_a_warm_up(monkeypatch):
    # a fake trial whose wall is set by the method (ours 3x replay), manual not applicable to
    # slide_peg: the warm-up trial is not timed, the ratio is of the timed trials' means
    calls = []
    cost = {"ours": 0.3, "replay": 0.1, "manual": 0.2}

    def fake_trial(skill, method, seed):
        calls.append((skill, method, seed))
        if method == "manual" and skill == "slide_peg":
            return {"applicable": False, "success": False, "build_s": 0.0, "run_s": 0.0}
        first = sum(c[:2] == (skill, method) for c in calls) == 1
        run = 100.0 if first else cost[method] * (1 + (seed % 2))  # the warm-up is slow
        return {"applicable": True, "success": method != "replay", "build_s": 0.01,
                "run_s": run}

    monkeypatch.setattr(bench, "run_trial", fake_trial)
    res = bench.benchmark_trial_walls(["press_pcb", "slide_peg"], ["ours", "replay", "manual"],
                                      seed=3, trials=2)
    seeds = [bench.trial_seed(3, i) for i in range(2)]
    assert res["trial_wall_seeds"] == seeds
    per = res["trial_wall_s"]["press_pcb"]
    mult = np.mean([1 + (s % 2) for s in seeds])
    assert per["ours"]["wall_s"] == pytest.approx(0.01 + 0.3 * mult)
    assert per["replay"]["successes"] == 0 and per["ours"]["successes"] == 2
    assert per["ours_over_replay"] == pytest.approx((0.01 + 0.3 * mult) / (0.01 + 0.1 * mult))
    assert "manual" in per and "manual" not in res["trial_wall_s"]["slide_peg"]
    assert res["trial_ours_over_replay"] == max(
        p["ours_over_replay_cpu"] for p in res["trial_wall_s"].values())
    assert len(calls) == 2 * 3 * 3 - 2  # warm-up + 2 per pair; manual on slide_peg: one probe
    json.dumps(res)
    with pytest.raises(ValueError, match="unknown skill"):
        bench.benchmark_trial_walls(["juggle"])
    with pytest.raises(ValueError, match="no skills or no methods"):
        bench.benchmark_trial_walls([], ["ours"])
    with pytest.raises(ValueError, match="positive integer"):
        bench.benchmark_trial_walls(["press_pcb"], trials=0)


def test_target_report():
    rep = bench.target_report({"learn_s": 0.7, "replan_exec_ms": 0.5, "sim_rtf": 12.0,
                               "replan_synthetic_ms": "n/a"})
    assert rep["learn_s"]["met"] is False and rep["learn_s"]["target"] == "<= 0.5"
    assert rep["replan_exec_ms"]["met"] is True and rep["sim_rtf"]["met"] is True
    assert "replan_synthetic_ms" not in rep  # not a number: not judged


def test_run_benchmarks_records_machine_seeds_targets_and_errors(monkeypatch, capsys):
    def broken(*a, **k):
        raise RuntimeError("solver exploded")

    monkeypatch.setattr(bench, "benchmark_learning", broken)
    monkeypatch.setattr(bench, "benchmark_replan_exec",
                        lambda skills, seed: {"replan_exec_ms": 0.5, "replan_exec_n": 3})
    rc = bench.main(json_out=True, sections=["learn", "replan_exec"])
    out, err = capsys.readouterr()
    assert rc == 1  # a failed section is an error exit, not a silent gap
    assert "learn failed" in err and "solver exploded" in err
    res = json.loads(out.strip().splitlines()[-1])
    assert res["errors"] == {"learn": "RuntimeError: solver exploded"}
    assert res["targets"]["replan_exec_ms"]["met"] is True and "learn_s" not in res["targets"]
    m = res["machine"]
    assert m["cores"] >= 1 and len(m["load_start"]) == 3 and len(m["load_end"]) == 3
    assert res["seeds"] == {"synthetic": bench.SYNTHETIC_SEED, "replan_exec": 3,
                            "trials": bench.TRIAL_WALL_SEED}
    assert "ERROR in learn" in out


def test_bad_section_and_cli_parsing(monkeypatch):
    with pytest.raises(ValueError, match="unknown benchmark section"):
        bench.run_benchmarks(sections=["everything"], progress=False)
    seen = {}
    monkeypatch.setattr(bench, "main", lambda **kw: seen.update(kw) or 0)
    assert bench.bench_main(["--only", "learn", "--learn-skill", "pick_shaft",
                             "--replan-skills", "slide_peg", "--replan-seed", "4"]) == 0
    assert seen["sections"] == ["learn"] and seen["learn_skill"] == "pick_shaft"
    assert seen["replan_skills"] == ["slide_peg"] and seen["replan_seed"] == 4
    assert bench.bench_main(["--only", "trials", "--trial-skills", "press_pcb",
                             "--trial-methods", "ours,replay", "--trial-seed", "7",
                             "--trials", "3"]) == 0
    assert seen["sections"] == ["trials"] and seen["trial_skills"] == ["press_pcb"]
    assert seen["trial_methods"] == ["ours", "replay"]
    assert seen["trial_seed_base"] == 7 and seen["trials"] == 3
