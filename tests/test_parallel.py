"""lfd.eval.parallel (in-process, joblib, Dask give the same results; failures keep their spec) and
lfd.eval.sweeps (Wilson intervals, summaries, sweeps that write their files, CSV text as pandas
writes it, the method registry)."""

from __future__ import annotations

import json
import math
import sys
import time

import cloudpickle  # pinned in environment.lock: a missing one is a failure, not a skip
import numpy as np
import pandas as pd
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from lfd import provenance
from lfd.eval import methods as registry
from lfd.eval import sweeps
from lfd.eval.parallel import TrialError, TrialsFailed, describe_spec, map_trials
from lfd.eval.sweeps import csv_text, read_csv_rows, wilson_interval
from lfd.paper.tables import load_sweep, run_sweep, summarize

# the cheap trial functions below travel to worker processes by value, so the workers need
# not import this test module
cloudpickle.register_pickle_by_value(sys.modules[__name__])

BAD_SEED = 1234


def _specs(n: int = 12) -> list[dict]:
    return [{"skill": "pick_shaft", "method": m, "trial": i, "seed": 1000 + i}
            for i in range(n // 2) for m in ("oracle", "pose")]


def _cheap(spec: dict) -> dict:
    """A seeded stand-in for a trial; the first of every three is slow so that workers finish
    out of order."""
    if spec["trial"] % 3 == 0:
        time.sleep(0.05)
    rng = np.random.default_rng(spec["seed"])
    return {**spec, "x": rng.normal(size=3).tolist(), "success": bool(rng.random() < 0.7)}


def _flaky(spec: dict) -> dict:
    """Like :func:`_cheap`, but raises for the seed :data:`BAD_SEED`."""
    if spec["seed"] == BAD_SEED:
        raise RuntimeError("gripper exploded")
    return _cheap(spec)


@pytest.fixture(scope="module")
def cluster():
    import dask.distributed as distributed

    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  dashboard_address=None) as c:
        yield c


def _without_timing(records: list[dict]) -> list[dict]:
    return [{k: v for k, v in r.items() if k not in ("build_s", "run_s")} for r in records]


def test_joblib_matches_in_process_and_keeps_order():
    specs = _specs()
    serial = map_trials(_cheap, specs, n_jobs=1, progress=False)
    assert [(r["method"], r["trial"]) for r in serial] == [(s["method"], s["trial"]) for s in specs]
    assert map_trials(_cheap, specs, n_jobs=2, progress=False) == serial
    assert map_trials(_cheap, specs, n_jobs=-1, progress=False) == serial


def test_dask_matches_in_process(cluster):
    specs = _specs()
    serial = map_trials(_cheap, specs, n_jobs=1, progress=False)
    assert map_trials(_cheap, specs, scheduler=cluster.scheduler_address, progress=False) == serial
    assert map_trials(_cheap, specs, scheduler=cluster, progress=False) == serial


def test_run_trials_on_dask_matches_in_process(cluster):
    from lfd.paper.tables import run_trials

    df1, rec1 = run_trials(["pick_shaft"], ["oracle"], 1, seed=5, n_jobs=1, progress=False)
    df2, rec2 = run_trials(["pick_shaft"], ["oracle"], 1, seed=5, progress=False,
                           scheduler=cluster.scheduler_address)
    assert _without_timing(rec2) == _without_timing(rec1)
    cols = ["skill", "method", "trials", "successes", "rate", "failures", "seed"]
    pd.testing.assert_frame_equal(df2[cols], df1[cols])
    assert rec1[0]["success"], rec1[0]["reason"]


@pytest.mark.parametrize("backend", ["in-process", "joblib", "dask"])
def test_failing_trial_reported_with_spec_others_kept(backend, request):
    specs = _specs()
    specs[5]["seed"] = BAD_SEED
    kw = {"in-process": {"n_jobs": 1}, "joblib": {"n_jobs": 2}}.get(backend)
    if kw is None:
        kw = {"scheduler": request.getfixturevalue("cluster").scheduler_address}
    with pytest.raises(TrialsFailed) as info:
        map_trials(_flaky, specs, progress=False, **kw)
    e = info.value
    assert len(e.failures) == 1 and e.failures[0].index == 5 and e.failures[0].spec == specs[5]
    assert e.failures[0].exc_type == "RuntimeError" and "gripper exploded" in str(e)
    assert f"skill='pick_shaft', method='pose', trial=2, seed={BAD_SEED}" in str(e)
    assert "Traceback" in e.failures[0].traceback
    good = [_cheap(s) for i, s in enumerate(specs) if i != 5]
    assert [r for i, r in enumerate(e.results) if i != 5] == good
    flagged = map_trials(_flaky, specs, progress=False, on_error="return", **kw)
    assert isinstance(flagged[5], TrialError)
    assert [r for i, r in enumerate(flagged) if i != 5] == good


def test_bad_arguments():
    with pytest.raises(ValueError):
        map_trials(_cheap, _specs(), n_jobs=0)
    with pytest.raises(ValueError):
        map_trials(_cheap, _specs(), on_error="ignore")
    assert describe_spec((1, 2)) == "(1, 2)"
    assert map_trials(_cheap, [], n_jobs=2, progress=False) == []


@pytest.mark.parametrize("k, n, lo, hi", [
    (9, 10, 0.5958, 0.9821),
    (5, 10, 0.2366, 0.7634),
    (0, 10, 0.0, 0.2775),
    (10, 10, 0.7225, 1.0),
    (1, 1, 0.2065, 1.0),
    (80, 100, 0.7112, 0.8666),
])
def test_wilson_interval_known_values(k, n, lo, hi):
    got = wilson_interval(k, n)
    assert got == pytest.approx((lo, hi), abs=5e-5)
    assert 0.0 <= got[0] <= k / n <= got[1] <= 1.0


def test_wilson_interval_edges():
    assert all(math.isnan(v) for v in wilson_interval(0, 0))
    with pytest.raises(ValueError):
        wilson_interval(3, 2)
    lo90, hi90 = wilson_interval(9, 10, confidence=0.90)
    lo95, hi95 = wilson_interval(9, 10)
    assert lo95 < lo90 < 0.9 < hi90 < hi95


def test_summarize_counts_intervals_na_and_errors():
    df = pd.DataFrame(
        [{"skill": "a", "method": "m", "success": i < 9, "reason": "success" if i < 9 else "slip",
          "applicable": True, "error": ""} for i in range(10)]
        + [{"skill": "a", "method": "manual", "success": False, "reason": "n/a",
            "applicable": False, "error": ""}] * 2
        + [{"skill": "b", "method": "m", "success": True, "reason": "success",
            "applicable": True, "error": ""},
           {"skill": "b", "method": "m", "success": False, "reason": "error",
            "applicable": True, "error": "RuntimeError: boom"}])
    s = summarize(df).set_index(["skill", "method"])
    assert list(s.index) == [("a", "m"), ("a", "manual"), ("b", "m")]
    a = s.loc[("a", "m")]
    assert (a.trials, a.successes, a.failures, a.errors) == (10, 9, "slip:1", 0)
    assert (a.ci_low, a.ci_high) == pytest.approx((0.5958, 0.9821), abs=5e-5)
    na = s.loc[("a", "manual")]
    assert na.failures == "N/A" and pd.isna(na.successes) and math.isnan(na.rate)
    b = s.loc[("b", "m")]
    assert (b.trials, b.successes, b.errors, b.rate) == (1, 1, 1, 1.0)


def test_run_sweep_writes_trials_and_metadata(tmp_path, monkeypatch):
    from lfd.eval import trials

    def boom(task, seed):
        raise RuntimeError("no such controller")

    monkeypatch.setitem(trials.METHODS, "boom", boom)
    summary, df = run_sweep("unit", ["pick_shaft"], ["oracle", "boom"], 1, seed=11, n_jobs=1,
                            progress=False, results_dir=tmp_path, on_error="keep")
    seed0 = trials.trial_seed(11, 0)
    assert list(df[["method", "trial", "seed"]].itertuples(index=False, name=None)) == [
        ("oracle", 0, seed0), ("boom", 0, seed0)]
    ok, bad = df.iloc[0], df.iloc[1]
    assert ok.success and ok.reason == "success" and ok.error == ""
    assert "lift_mm" in json.loads(ok.metrics)
    assert bad.reason == "error" and bad.error == "RuntimeError: no such controller"
    back, meta = load_sweep("unit", tmp_path)
    assert back.loc[0, "metrics"] == json.loads(ok.metrics) and back.loc[0, "seed"] == seed0
    assert meta["seed"] == 11 and meta["errors"] == 1 and meta["trials"] == 1
    block = meta["provenance"]
    assert set(block["versions"]) >= {"lfd", "mujoco", "numpy", "scipy", "python"}
    assert block["results_hash"] == provenance.results_hash()
    assert isinstance(block["commit"], str) and block["seed"] == 11 and block["tuning"]
    assert "created" not in meta and "versions" not in meta  # stamped once, in the block
    assert meta["command"].startswith("lfd sweep trials --name unit --skills pick_shaft")
    assert "--seed 11" in meta["command"] and meta["wall_s"] > 0
    rows = {r["method"]: r for r in meta["summary"]}
    assert rows["oracle"]["successes"] == 1 and rows["boom"]["errors"] == 1
    assert rows["boom"]["trials"] == 0 and rows["boom"]["rate"] is None
    with pytest.raises(TrialsFailed, match=f"method='boom', trial=0, seed={seed0}"):
        run_sweep("unit2", ["pick_shaft"], ["boom"], 1, seed=11, n_jobs=1, progress=False,
                  results_dir=tmp_path)
    assert (tmp_path / "unit2.csv").exists() and (tmp_path / "unit2.json").exists()


# --- CSV text as pandas writes it -------------------------------------------------------------
_CELLS = st.one_of(
    st.none(), st.booleans(), st.integers(-2**63, 2**63 - 1),
    st.floats(allow_nan=True, allow_infinity=False), st.just(-0.0),
    st.text(alphabet=st.sampled_from('ab, "\n\r;:{}'), max_size=6))


def _column(kind: str):
    """Values of one column: all of one kind (with missing ones), or anything."""
    value = {"bool": st.booleans(), "int": st.integers(-2**63, 2**63 - 1),
             "float": st.floats(allow_infinity=False), "text": st.text(max_size=5),
             "any": _CELLS}[kind]
    return st.one_of(value, st.none()) if kind != "any" else value


@settings(max_examples=200, deadline=None)
@given(st.data())
def test_csv_text_is_pandas_to_csv(data):
    """csv_text writes what ``pd.DataFrame(rows, columns=...).to_csv(index=False)`` writes, for
    columns of booleans, integers, floats, text or a mix, with missing cells (None, NaN or an
    absent key), quotes, commas and line breaks."""
    kinds = data.draw(st.lists(st.sampled_from(["bool", "int", "float", "text", "any"]),
                               min_size=1, max_size=5))
    columns = [f"c{i}" for i in range(len(kinds))]
    n = data.draw(st.integers(1, 6))
    rows = []
    for _ in range(n):
        row = {}
        for c, k in zip(columns, kinds, strict=True):
            if not data.draw(st.booleans(), label="absent") or k == "any":
                row[c] = data.draw(_column(k))
        rows.append(row)
    assert csv_text(rows, columns) == pd.DataFrame(rows, columns=columns).to_csv(index=False)


def test_csv_text_nullable_int_and_read_back(tmp_path):
    rows = [{"skill": "a", "successes": 3, "rate": 0.3}, {"skill": "b", "successes": None,
                                                           "rate": float("nan")}]
    df = pd.DataFrame(rows)
    df["successes"] = df["successes"].astype("Int64")
    text = csv_text(rows, ["skill", "successes", "rate"], nullable_int=["successes"])
    assert text == df.to_csv(index=False) == "skill,successes,rate\na,3,0.3\nb,,\n"
    (tmp_path / "x.csv").write_text(text)
    cols, back = read_csv_rows(tmp_path / "x.csv", {"rate": sweeps.parse_float})
    assert cols == ["skill", "successes", "rate"]
    assert back[0] == {"skill": "a", "successes": "3", "rate": 0.3}
    assert back[1]["successes"] == "" and math.isnan(back[1]["rate"])


def test_plain_summary_is_the_frame_summary():
    """The plain rows of lfd.eval.sweeps.summarize are the DataFrame of lfd.paper.tables'."""
    rows = ([{"skill": "a", "method": "m", "success": i < 2, "reason": "slip", "applicable": True,
              "error": ""} for i in range(3)]
            + [{"skill": "a", "method": "n", "success": False, "reason": "n/a",
                "applicable": False, "error": ""}])
    plain = sweeps.summarize(rows)
    frame = summarize(pd.DataFrame(rows))
    assert [r["successes"] for r in plain] == [2, None]
    assert list(frame.columns) == sweeps.SUMMARY_COLUMNS
    assert str(frame["successes"].dtype) == "Int64"
    assert frame.iloc[0].to_dict() == {k: v for k, v in plain[0].items()}


# --- the method registry ----------------------------------------------------------------------
def test_one_registry():
    from lfd.eval import ablations, baselines, trials

    assert trials.METHODS is registry.METHODS
    for name in ("oracle", "pose-oracle", "ours", "pose", "replay", "manual", "ours-fixedK"):
        assert name in registry.METHODS
    assert registry.METHODS["replay"] is baselines.EVALUATION_METHODS["replay"]
    assert registry.METHODS["ours-N6"] is ablations.EVALUATION_METHODS["ours-N6"]
    assert registry.applies("manual", "insert_shaft")
    assert not registry.applies("manual", "press_pcb")
    with pytest.raises(ValueError, match="unknown method 'nope'; registered: .*oracle"):
        registry.get_method("nope")


def test_register_as_decorator(monkeypatch):
    monkeypatch.setattr(registry, "METHODS", dict(registry.METHODS))

    @registry.register("_unit")
    def unit(task, seed):
        return {}

    assert registry.get_method("_unit") is unit and registry.applies("_unit", "any_skill")
