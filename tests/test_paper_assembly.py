"""The Assembly page's helpers (lfd.paper.assembly_page) on small inputs."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np

from lfd.eval import assembly
from lfd.paper import assembly_page as page

CHAIN = ("a", "b", "c")


def outcome(skill, success, reason="success"):
    return SimpleNamespace(skill=skill, success=success, reason=reason)


def test_failure_summary():
    all_ok = [outcome(s, True) for s in CHAIN]
    assert page.failure_summary(all_ok, CHAIN) == "Every skill of this chain passed its check."
    chain = [outcome("a", True), outcome("b", False, "no_click"), outcome("c", False, "jammed")]
    text = page.failure_summary(chain, CHAIN)
    assert text == ("Failures in this chain:\n\n"
                    "* `b`: **no_click** (every skill before it passed)\n"
                    "* `c`: **jammed** (after the failure of b upstream)")


def test_same_draws_after_the_json_round_trip():
    info = {"mu": np.float64(0.3), "n": np.int64(2), "ok": np.bool_(True),
            "xy": np.array([0.1, 0.2]), "pair": (1, 2), "k": {3: 1.5}}
    saved = {"mu": 0.3, "n": 2, "ok": True, "xy": [0.1, 0.2], "pair": [1, 2], "k": {"3": 1.5}}
    assert page.same_draws(info, saved)
    assert not page.same_draws({**info, "n": np.int64(3)}, saved)


def test_check_metrics_cover_the_chain():
    assert set(page.CHECK_METRICS) == set(assembly.CHAIN)
