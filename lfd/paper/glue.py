"""The one glue helper of the book: values computed by :mod:`lfd.paper` into the pages' text.

A page computes its values with one call into its :mod:`lfd.paper` module, which returns a plain
mapping ``{name: value}``, and hands it to :func:`glue_values`; the text reads them with
``{glue:text}`name:.1f``` (numbers) or ``{glue:md}`name``` (Markdown snippets).

The conversions, and why:

* numpy scalars become Python ``int`` / ``float``: numpy 2 prints its scalars as
  ``np.float64(...)``, which is what ``{glue:text}`` would show;
* a :class:`Md` (a ``str`` that is Markdown, what the verdict functions return for a phrase)
  becomes an :class:`IPython.display.Markdown`, which ``{glue:md}`` renders;
* a ``bool`` becomes the Markdown "yes" / "no";
* anything else (an IPython display object, a figure) is glued as it is.

The verdict functions return :class:`Md` rather than IPython objects so that they stay plain
values: a test compares them with strings.
"""

from __future__ import annotations

import numbers
from collections.abc import Mapping
from typing import Any

import numpy as np
from IPython.display import Markdown
from myst_nb import glue

__all__ = ["Md", "glue_value", "glue_values", "gl", "to_glue", "span", "signed_percent"]


class Md(str):
    """A Markdown snippet for ``{glue:md}`` (a ``str``; :func:`to_glue` makes it Markdown)."""

    __slots__ = ()


def to_glue(value: Any) -> Any:
    """The object to glue for ``value`` (see the module docstring for the conversions)."""
    if isinstance(value, Md):
        return Markdown(str(value))
    if isinstance(value, (bool, np.bool_)):
        return Markdown("yes" if value else "no")
    if isinstance(value, (numbers.Integral, np.integer)):
        return int(value)
    if isinstance(value, (numbers.Real, np.floating)):
        return float(value)
    if isinstance(value, np.ndarray) and value.ndim == 0:
        return to_glue(value.item())
    return value


def glue_value(name: str, value: Any) -> None:
    """Glue one value under ``name`` for the text (not displayed where it is computed)."""
    glue(name, to_glue(value), display=False)


#: The short name the pages call: ``gl("n_trials", 10)``.
gl = glue_value


def glue_values(values: Mapping[str, Any]) -> None:
    """Glue every ``name: value`` of ``values`` (in order), as :func:`glue_value` does."""
    for name, value in values.items():
        glue_value(name, value)


def span(lo: float, hi: float, fmt: str = ".0f", unit: str = "") -> Md:
    """``"lo to hi unit"``, or one value when both print alike (for ``{glue:md}``)."""
    a, b = format(lo, fmt), format(hi, fmt)
    return Md(f"{a}{unit}" if a == b else f"{a} to {b}{unit}")


def signed_percent(x: float) -> Md:
    """A fraction as a signed whole percentage, ``"+12 %"``, and ``"0 %"`` (never ``"-0 %"``)."""
    v = round(100 * x)
    return Md(f"{v:+d} %" if v else "0 %")
