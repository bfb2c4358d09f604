"""lfd.paper.provenance: what a page says of a stored result's origin, on synthetic records
(fresh, stale by the code or by the demonstrations, without a hash, changed while it ran)."""

from __future__ import annotations

import json

from lfd import provenance
from lfd.paper import provenance as pv
from lfd.paper.glue import Md

NOW = {"results_hash": "a" * 64, "code_hash": "c" * 64, "demos_hash": "d" * 64}


def block(**changes) -> dict:
    b = {"commit": "0123456789abcdef" * 2 + "01234567", "dirty": False, **NOW,
         "versions": {"lfd": "0.1.0"}, "created": "2026-12-22T05:00:00+00:00", "seed": 424242,
         "seed_drawn": "2026-12-22", "tuning": False}
    return {**b, **changes}


def test_a_fresh_result_matches_and_shows_commit_hash_time_and_seed():
    note = pv.provenance_note({"provenance": block()}, NOW)
    assert isinstance(note, Md)
    assert "**matches the current code**" in note and "STALE" not in note
    for part in ("`aaaaaaaa`", "Commit `0123456`", "recorded 2026-12-22T05:00:00+00:00",
                 "base seed 424242, drawn 2026-12-22"):
        assert part in note, part
    assert not pv.is_stale({"provenance": block()}, NOW)


def test_a_stale_result_says_so_plainly_with_both_hashes_and_what_changed():
    meta = {"provenance": block(results_hash="b" * 64, code_hash="e" * 64)}
    note = pv.provenance_note(meta, NOW)
    assert note.startswith("**STALE: lfd has changed since these numbers were computed**")
    assert "results hash `bbbbbbbb`, now `aaaaaaaa`; changed: the code)" in note
    assert "rerun `nox -s sweeps`" in note and pv.is_stale(meta, NOW)
    both = pv.provenance_note({"provenance": block(results_hash="b" * 64, code_hash="e" * 64,
                                                   demos_hash="f" * 64)}, NOW)
    assert "changed: the code and the demonstrations" in both


def test_a_record_without_a_hash_is_treated_as_stale():
    legacy = {"name": "table2_100", "seed": 3000, "created": "2026-12-14T01:07:28+00:00",
              "versions": {"lfd": "0.1.0"}, "source_hash": "d668c4f2" * 8}
    note = pv.provenance_note(legacy, NOW)
    assert note.startswith("**No provenance recorded: treat as stale.**")
    assert "base seed 3000, a **tuning seed**" in note and "No commit recorded" in note
    assert pv.is_stale(legacy, NOW)
    assert pv.recorded(legacy)["versions"] == {"lfd": "0.1.0"}
    changed = {"provenance": block(results_hash=None, note="lfd changed while the trials ran")}
    note = pv.provenance_note(changed, NOW)
    assert "treat as stale" in note and "(lfd changed while the trials ran)" in note


def test_tuning_runs_and_uncommitted_trees_are_labelled():
    tuning = pv.provenance_note({"provenance": block(seed=0, seed_drawn=None, tuning=True,
                                                     dirty=True)}, NOW)
    assert "base seed 0, a **tuning seed**" in tuning
    assert "Commit `0123456` with uncommitted changes" in tuning
    undated = pv.provenance_note({"provenance": block(seed_drawn=None, tuning=True)}, NOW)
    assert "**tuning** run (no date of drawing recorded)" in undated


def test_the_glue_values_and_a_record_stamped_now(tmp_path):
    meta = json.loads(json.dumps({"seed": 7, "provenance": provenance.stamp(7)}))
    values = pv.provenance_values(meta)
    assert set(values) == {"provenance", "provenance_stale"}
    assert values["provenance_stale"] is False and "matches the current code" in values[
        "provenance"]
    assert pv.current_hashes()["results_hash"] == provenance.results_hash()
