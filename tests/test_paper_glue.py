"""The one glue helper of the book (lfd.paper.glue): what each value is glued as."""

from __future__ import annotations

import numpy as np
from hypothesis import given
from hypothesis import strategies as st
from IPython.display import Markdown

from lfd.paper.glue import Md, to_glue


@given(st.integers(-10**9, 10**9))
def test_integers_become_python_ints(i):
    for v in (i, np.int64(i)):
        out = to_glue(v)
        assert type(out) is int and out == i


@given(st.floats(allow_nan=False, allow_infinity=False, width=64))
def test_floats_become_python_floats(x):
    for v in (x, np.float64(x), np.array(x)):
        out = to_glue(v)
        assert type(out) is float and out == x
        assert repr(out) == repr(x)  # what {glue:text} shows, never "np.float64(...)"


def test_markdown_and_booleans():
    out = to_glue(Md("`ours` **wins**"))
    assert isinstance(out, Markdown) and out.data == "`ours` **wins**"
    assert to_glue(True).data == "yes" and to_glue(np.bool_(False)).data == "no"
    m = Markdown("as is")
    assert to_glue(m) is m
    assert to_glue("plain text") == "plain text" and type(to_glue("plain text")) is str
