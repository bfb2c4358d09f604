"""The journal of a run of trials: every finished trial appended to a file as it completes, so
that an interrupted or failed run loses nothing and ``--resume`` continues it.

A journal is a JSON-lines file next to the run's outputs (``<output>.partial.jsonl``): one line
per finished trial, ``{"spec": ..., "result": ...}``, flushed to disk before the next trial is
taken. JSON keeps Python's floats, integers, booleans, strings and None exactly (floats by their
shortest repr, NaN as ``NaN``), so a result read back is the result that was written, and a
resumed run writes exactly the rows of an uninterrupted one.

Resuming matches journal lines to the run's specs by equality of the spec (a spec is a dict of
JSON values: skill, method, trial, seed, options). A line whose spec the run does not have
(another seed, skill or method) is refused, so that a journal is never mixed with another run's
trials; a trial that raised is not journalled and is run again. The journal is removed when the
run has finished without errors: its outputs hold everything then.
"""

from __future__ import annotations

import json
import os
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

__all__ = ["TrialJournal", "journal_path", "ResumeError"]


class ResumeError(ValueError):
    """A journal that cannot be continued: it exists without ``resume``, or it holds trials of
    other arguments."""


def journal_path(output: str | os.PathLike) -> Path:
    """The journal of a run whose main output is ``output``: ``f.csv`` ->
    ``f.csv.partial.jsonl``."""
    p = Path(output)
    return p.with_name(p.name + ".partial.jsonl")


def _plain(o: Any) -> Any:
    """``o`` as JSON values (numpy scalars and arrays via ``item``/``tolist``)."""
    if isinstance(o, Mapping):
        return {str(k): _plain(v) for k, v in o.items()}
    if isinstance(o, list | tuple):
        return [_plain(v) for v in o]
    if hasattr(o, "tolist"):
        return o.tolist()
    return o


def _key(spec: Mapping) -> str:
    return json.dumps(_plain(spec), sort_keys=True)


class TrialJournal:
    """Append-only journal of finished trials (see the module docstring).

    Parameters
    ----------
    path
        The journal file (:func:`journal_path` of the run's output).
    specs
        Every trial spec of the run, in order.
    resume
        Continue an existing journal; without it an existing journal with trials in it is
        refused (:class:`ResumeError`), so that no finished trial is overwritten by accident.
    option
        The option that resumes, named in the messages (``--resume``).
    """

    def __init__(self, path: str | os.PathLike, specs: Sequence[Mapping], *, resume: bool,
                 option: str = "--resume"):
        self.path = Path(path)
        self.specs = list(specs)
        keys = {_key(s): i for i, s in enumerate(self.specs)}
        self.done: dict[int, Any] = {}
        lines = self._read()
        if lines and not resume:
            raise ResumeError(f"{self.path} holds {len(lines)} finished trial(s) of an earlier "
                              f"run; pass {option} to continue it, or delete the file")
        for n, line in enumerate(lines, 1):
            i = keys.get(_key(line["spec"]))
            if i is None:
                raise ResumeError(
                    f"{self.path}: line {n} is a trial of other arguments ({line['spec']}); "
                    f"{option} needs the arguments of the interrupted run")
            self.done[i] = line["result"]
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._fh = open(self.path, "a", encoding="utf-8")  # noqa: SIM115 - closed in close()

    def _read(self) -> list[dict]:
        """The journal's lines; a last line cut short by an interruption is dropped from the
        file (that trial runs again)."""
        if not self.path.exists():
            return []
        out, good = [], 0
        with open(self.path, "rb") as fh:
            data = fh.read()
        for n, raw in enumerate(data.splitlines(keepends=True), 1):
            try:
                line = json.loads(raw)
                line["spec"], line["result"]  # noqa: B018 - both keys must be there
            except (json.JSONDecodeError, KeyError, TypeError, UnicodeDecodeError):
                if raw.endswith(b"\n"):
                    raise ResumeError(f"{self.path}: line {n} is not a journal line") from None
                break
            out.append(line)
            good += len(raw)
        if good < len(data):
            with open(self.path, "r+b") as fh:
                fh.truncate(good)
        return out

    @property
    def pending(self) -> list[int]:
        """Indices (into ``specs``) of the trials still to run."""
        return [i for i in range(len(self.specs)) if i not in self.done]

    def append(self, index: int, result: Any) -> None:
        """Journal the finished trial ``specs[index]`` (on disk before this returns)."""
        result = _plain(result)
        self._fh.write(json.dumps({"spec": _plain(self.specs[index]), "result": result}) + "\n")
        self._fh.flush()
        os.fsync(self._fh.fileno())
        self.done[index] = result

    def close(self, *, remove: bool = False) -> None:
        """Close the file; ``remove``: delete it (the run's outputs hold everything)."""
        if not self._fh.closed:
            self._fh.close()
        if remove:
            self.path.unlink(missing_ok=True)

    def __enter__(self) -> TrialJournal:
        return self

    def __exit__(self, *exc) -> None:
        self.close()
