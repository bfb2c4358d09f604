"""Classroom mode: one switch that makes every page of the book run in a couple of minutes.

Set the environment variable ``LFD_CLASSROOM=1`` (:data:`ENV`) before a page's kernel starts
(``nox -s book_classroom`` does, and so does ``LFD_CLASSROOM=1 nox -s lab``). Pages then ask
:func:`trials` for their trial counts, scene lists and horizons (the classroom value instead of
the reference one) and call :func:`banner`, which puts a visible admonition on the page saying
that its numbers come from the reduced run. The reference build (``nox -s book``) leaves the
variable unset; its pages are the ones whose text is about the paper's numbers.

The switch is read here and nowhere else: a page never looks at the environment itself.
"""

from __future__ import annotations

import html
import os
from typing import TypeVar

from IPython.display import display

__all__ = ["ENV", "enabled", "trials", "banner", "Banner"]

#: The environment variable of the switch: ``1``/``true``/``yes``/``on`` turn classroom mode on,
#: ``0``/``false``/``no``/``off`` or unset leave it off (case-insensitive).
ENV = "LFD_CLASSROOM"
_ON = {"1", "true", "yes", "on"}
_OFF = {"", "0", "false", "no", "off"}

T = TypeVar("T")


def enabled() -> bool:
    """Whether classroom mode is on (``$LFD_CLASSROOM``, :data:`ENV`).

    Raises
    ------
    ValueError
        If the variable holds anything but one of the on/off words, so that a typo does not
        silently build the reference book."""
    raw = os.environ.get(ENV, "").strip().lower()
    if raw in _ON:
        return True
    if raw in _OFF:
        return False
    raise ValueError(f"${ENV} must be 1 or 0 (or true/false, yes/no, on/off), got {raw!r}")


def trials(normal: T, classroom: T) -> T:
    """``classroom`` in classroom mode, else ``normal``: a page's trial count, its list of scene
    seeds, a horizon or a grid, whatever makes the page slow."""
    return classroom if enabled() else normal


class Banner:
    """The admonition of a page in classroom mode (rendered as HTML, with a plain-text twin)."""

    def __init__(self, what: str = ""):
        self.what = what

    def body(self) -> str:
        if self.what:
            return (f"with {ENV}=1 this page ran a reduced computation: {self.what} Its numbers "
                    "and verdicts come from that run; the text around them was written about "
                    "the reference build (without the variable).")
        return (f"with {ENV}=1 the slow pages of this build run fewer trials and scenes; this "
                "page is fast already and runs as in the reference build.")

    def text(self) -> str:
        return f"Classroom mode: {self.body()}"

    def __repr__(self) -> str:
        return self.text()

    def _repr_html_(self) -> str:
        body = html.escape(self.body()[0].upper() + self.body()[1:])
        return ('<div class="admonition warning"><p class="admonition-title">Classroom mode</p>'
                f"<p>{body}</p></div>")


def banner(what: str = "") -> None:
    """Display the classroom-mode admonition (``what`` says what this page reduced, e.g. ``"1
    trial per cell instead of 10."``; empty for a page that runs unchanged); in the reference
    mode display nothing. Call it near a page's top. It returns ``None``, so a cell may end
    with it without showing it twice."""
    if not enabled():
        return
    display(Banner(what))
