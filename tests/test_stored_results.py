"""Every stored result under ``data/results`` was computed from the current code and
demonstrations: its recorded ``provenance.results_hash`` is :func:`lfd.provenance.results_hash`
now. A failure names the file; the remedy is to rerun ``nox -s sweeps``.

Marked ``stale_check`` (``nox -s results_fresh`` runs it alone) and part of the default run
(``nox -s tests``): any change that alters results fails the tests until ``nox -s sweeps`` is
rerun and the new results are committed.
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from lfd import provenance

pytestmark = pytest.mark.stale_check

RESULTS = Path(__file__).resolve().parents[1] / "data" / "results"
#: Every stored result's record (a sweep's ``<name>.json``, the assembly chain's record).
RECORDS = sorted(RESULTS.rglob("*.json"))


@pytest.fixture(scope="module")
def now() -> str:
    return provenance.results_hash()


def test_there_are_stored_results():
    assert RECORDS, f"no stored results under {RESULTS}"


@pytest.mark.parametrize("path", RECORDS, ids=lambda p: p.relative_to(RESULTS).as_posix())
def test_a_stored_result_matches_the_current_code(path, now):
    rel = path.relative_to(RESULTS.parents[1])
    block = json.loads(path.read_text()).get("provenance") or {}
    recorded = block.get("results_hash")
    assert recorded, (f"{rel} records no results hash (no provenance): rerun `nox -s sweeps`"
                      + (f" ({block['note']})" if block.get("note") else ""))
    assert recorded == now, (f"{rel} is stale: computed with results hash {recorded[:12]}, the "
                             f"code and demonstrations now give {now[:12]}; rerun "
                             f"`nox -s sweeps`")
