"""Classroom mode: one environment variable, read in one place."""

from __future__ import annotations

import pytest

from lfd.paper import classroom
from lfd.paper import success as table2


@pytest.mark.parametrize("value, on", [(None, False), ("", False), ("0", False), ("off", False),
                                       ("1", True), ("TRUE", True), (" yes ", True)])
def test_enabled(monkeypatch, value, on):
    if value is None:
        monkeypatch.delenv(classroom.ENV, raising=False)
    else:
        monkeypatch.setenv(classroom.ENV, value)
    assert classroom.enabled() is on
    assert classroom.trials(10, 1) == (1 if on else 10)
    assert classroom.trials([301, 302, 303], [301]) == ([301] if on else [301, 302, 303])


def test_a_typo_is_an_error(monkeypatch):
    monkeypatch.setenv(classroom.ENV, "classroom")
    with pytest.raises(ValueError, match="LFD_CLASSROOM"):
        classroom.enabled()


def test_banner_only_in_classroom_mode(monkeypatch):
    shown = []
    monkeypatch.setattr(classroom, "display", lambda obj: shown.append(obj))
    monkeypatch.delenv(classroom.ENV, raising=False)
    assert classroom.banner("1 trial per cell.") is None and shown == []
    monkeypatch.setenv(classroom.ENV, "1")
    assert classroom.banner("1 trial per cell.") is None
    [b] = shown
    assert "1 trial per cell." in repr(b)
    html = b._repr_html_()
    assert 'class="admonition warning"' in html and "Classroom mode" in html
    assert "reduced" in repr(b) and "reduced" not in repr(classroom.Banner())


def test_banner_escapes_html():
    assert "&lt;b&gt;" in classroom.Banner("<b>")._repr_html_()
    assert "<b>" not in classroom.Banner("<b>")._repr_html_()


def test_table2_trials_go_through_the_switch(monkeypatch):
    monkeypatch.delenv(table2.TRIALS_ENV, raising=False)
    monkeypatch.setenv(classroom.ENV, "1")
    assert table2.page_trials() == table2.CLASSROOM_TRIALS
    monkeypatch.setenv(table2.TRIALS_ENV, "3")  # an explicit count wins
    assert table2.page_trials() == 3
    monkeypatch.setenv(classroom.ENV, "0")
    monkeypatch.delenv(table2.TRIALS_ENV)
    assert table2.page_trials() == table2.PAPER_TRIALS
