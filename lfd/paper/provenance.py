"""What a page says about the origin of the stored result it reads: commit, results hash, when
it was recorded, the base seed and the date it was drawn, and whether lfd has changed since.

A stored result (a sweep's JSON record, the assembly chain's record) carries the ``provenance``
block of :func:`lfd.provenance.stamp`. :func:`provenance_note` turns it into one short Markdown
paragraph, which a page glues (:func:`provenance_values`) into an admonition near the top of its
results::

    :::{admonition} Where these numbers come from
    {glue:md}`provenance`
    :::

The verdict compares the recorded ``results_hash`` with :func:`lfd.provenance.results_hash` now
(the code that can change a number, and the demonstrations): equal, "matches the current code";
different, **STALE**, with both hashes, what changed (code, demonstrations) and the command that
recomputes it. A record without a results hash (written before records carried one, or whose
code changed while it ran) is called stale too: nothing says which code computed it.
"""

from __future__ import annotations

from collections.abc import Mapping

from lfd import provenance
from lfd.paper.glue import Md

__all__ = ["RERUN", "current_hashes", "recorded", "is_stale", "provenance_note",
           "provenance_values"]

#: The command that recomputes every stored result.
RERUN = "nox -s sweeps"


def current_hashes() -> dict[str, str]:
    """``{"results_hash", "code_hash", "demos_hash"}`` of the current code and demonstrations
    (:func:`lfd.provenance.results_hash` and its parts)."""
    code, demos = provenance.code_hash(), provenance.demos_hash()
    return {"results_hash": provenance.results_hash(code=code, demos=demos), "code_hash": code,
            "demos_hash": demos}


def recorded(meta: Mapping) -> dict:
    """The provenance block of a stored record ``meta`` (its ``provenance``). A record written
    before records carried the block gives what it has at its top level (``commit``,
    ``versions``, ``created``, ``seed``), with ``results_hash`` None."""
    block = meta.get("provenance")
    if isinstance(block, Mapping):
        out = dict(block)
    else:
        out = {k: meta[k] for k in ("commit", "versions", "created", "seed") if k in meta}
    out.setdefault("results_hash", None)
    out.setdefault("versions", {})
    if "seed" not in out and "seed" in meta:
        out["seed"] = meta["seed"]
    return out


def is_stale(meta: Mapping, now: Mapping | None = None) -> bool:
    """Whether the record's results hash is missing or differs from the current one (``now``:
    :func:`current_hashes`, computed if not given)."""
    h = recorded(meta)["results_hash"]
    if not h:
        return True
    return h != (current_hashes() if now is None else now)["results_hash"]


def _short(h: str | None, n: int = 8) -> str:
    return f"`{h[:n]}`" if h else "none"


def _origin(b: Mapping) -> str:
    """Commit, recording time, base seed and its drawing date (or the tuning label)."""
    commit = b.get("commit") or ""
    parts = [f"commit {_short(commit, 7)}" if commit else "no commit recorded"]
    if b.get("dirty"):
        parts[0] += " with uncommitted changes"
    parts.append(f"recorded {b['created']}" if b.get("created") else "no time recorded")
    seed = b.get("seed")
    if seed is None:
        parts.append("no base seed recorded")
    elif b.get("seed_drawn"):
        parts.append(f"base seed {seed}, drawn {b['seed_drawn']}")
    elif int(seed) in provenance.TUNING_SEEDS:
        parts.append(f"base seed {seed}, a **tuning seed** (looked at while tuning)")
    else:
        parts.append(f"base seed {seed}, **tuning** run (no date of drawing recorded)")
    return "; ".join(parts)


def provenance_note(meta: Mapping, now: Mapping | None = None) -> Md:
    """One short Markdown paragraph on where the stored record ``meta`` comes from and whether
    lfd has changed since (module docstring); ``now``: :func:`current_hashes` (computed if not
    given)."""
    b = recorded(meta)
    origin = _origin(b)
    h = b["results_hash"]
    if not h:
        why = f" ({b['note']})" if b.get("note") else ""
        return Md(f"**No provenance recorded: treat as stale.** These numbers carry no results "
                  f"hash{why}, so nothing says which code computed them; rerun `{RERUN}`. "
                  f"{origin[0].upper()}{origin[1:]}.")
    now = current_hashes() if now is None else now
    if h == now["results_hash"]:
        return Md(f"Results hash {_short(h)}: **matches the current code** and "
                  f"demonstrations. {origin[0].upper()}{origin[1:]}.")
    changed = [what for what, key in (("the code", "code_hash"),
                                      ("the demonstrations", "demos_hash"))
               if b.get(key) and now.get(key) and b[key] != now[key]]
    what = f"; changed: {' and '.join(changed)}" if changed else ""
    return Md(f"**STALE: lfd has changed since these numbers were computed** (results hash "
              f"{_short(h)}, now {_short(now['results_hash'])}{what}); rerun `{RERUN}`. "
              f"{origin[0].upper()}{origin[1:]}.")


def provenance_values(meta: Mapping, now: Mapping | None = None) -> dict:
    """The glue values of a page's provenance admonition: ``provenance`` (the
    :func:`provenance_note`) and ``provenance_stale`` (:func:`is_stale`, yes/no)."""
    now = current_hashes() if now is None else now
    return {"provenance": provenance_note(meta, now), "provenance_stale": is_stale(meta, now)}
