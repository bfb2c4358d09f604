"""Sweeps that keep their results: the one sweep runner, per-trial CSV, a JSON record of how to
rerun, Wilson intervals.

:func:`run_cells` is the runner of every sweep of lfd (this module's :func:`run_sweep`, the new
part poses of :mod:`lfd.eval.new_poses`, the ablations of :mod:`lfd.eval.ablations`): it maps a
picklable trial function over the trial specs (one per cell of (skill, method, options...) and
trial; trial ``i`` of base seed ``S`` uses ``lfd.eval.trials.trial_seed(S, i)``, the same scene
for every method) through :func:`lfd.eval.parallel.map_trials` (in-process, local cores, or a
Dask cluster: identical rows), turns a trial that raised into a row with reason ``error``, and
writes two files atomically (:func:`write_atomic`) into ``data/results/`` (:data:`DEFAULT_DIR`,
relative to the working directory like ``data/demos``):

``<name>.csv``
    one row per trial; for :func:`run_sweep` (:data:`TRIAL_COLUMNS`): ``skill, method, trial,
    seed, success, reason, metrics`` (the check's metrics as JSON), plus ``applicable`` (False
    for a method that does not apply to the skill, reason ``n/a``), ``error`` (empty, or
    ``Type: message`` if the trial raised; reason ``error``) and ``wall_s`` (build + run time of
    the trial).
``<name>.json``
    the record (:func:`sweep_record`): ``name``, ``summary`` (:func:`summarize` rows), the
    sweep's parameters (for :func:`run_sweep`: ``seed`` (the base seed), ``skills``,
    ``methods``, ``trials``), ``provenance`` (:func:`lfd.provenance.stamp`: commit, results
    hash, versions, created, base seed and the date it was drawn, or ``tuning``), ``command``
    (the command line that reruns the sweep, e.g. ``lfd sweep trials ...``), ``wall_s`` (wall
    time of the sweep), ``backend`` and ``errors``.

Provenance is stamped by :func:`run_cells` before the first trial; if what
:func:`lfd.provenance.results_hash` covers has changed by the time the trials are done (code
edited while the sweep ran), the block's ``results_hash`` is ``None`` with a ``note`` saying so,
and every page treats the record as stale. A journalled sweep keeps the results hash it started
with beside its journal (``<name>.csv.provenance.partial.jsonl``, :func:`journal_stamp`), and
``resume`` refuses a journal whose trials were computed by other code or demonstrations: the
record of a resumed sweep would otherwise claim the current hash for trials it did not run.

Rows are plain dicts and tables plain lists of them: :func:`csv_text` writes them with the
:mod:`csv` module in the format of pandas' ``DataFrame.to_csv(index=False)`` (so files written
before and after this module dropped pandas are byte-identical), :func:`read_csv_rows` reads
them back with typed columns. DataFrame views of these functions, for the book, are in
:mod:`lfd.paper.tables`.

:func:`summarize` turns per-trial rows into successes/trials per (skill, method) with a 95 %
Wilson score interval (:func:`wilson_interval`); :func:`load_sweep` reads a sweep back.
"""

from __future__ import annotations

import csv
import io
import json
import math
import numbers
import shlex
import time
from collections import Counter
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from statistics import NormalDist

from lfd import provenance
from lfd.eval.journal import ResumeError, TrialJournal, journal_path
from lfd.eval.parallel import TrialError, TrialsFailed, map_trials
from lfd.io import write_atomic
from lfd.sim.tasks.params import DEFAULT_PERCEPTION, DEFAULT_PLANT, perception_level, plant_level

__all__ = ["DEFAULT_DIR", "TRIAL_COLUMNS", "SUMMARY_COLUMNS", "wilson_interval",
           "summarize", "SweepResult", "run_cells", "map_journalled", "journal_stamp",
           "sweep_record", "stamp_after", "backend_name", "error_row", "perception_fields",
           "run_sweep", "load_sweep", "trial_frame", "sweep_trial", "sweep_command", "seed_args",
           "json_default", "json_value", "metrics_json", "write_atomic",
           "csv_text", "read_csv_rows", "parse_float", "parse_bool", "parse_metrics",
           "format_table"]

#: Where :func:`run_sweep` writes ``<name>.csv`` and ``<name>.json`` by default.
DEFAULT_DIR = Path("data/results")

#: Columns of the per-trial CSV, in order.
TRIAL_COLUMNS = ["skill", "method", "trial", "seed", "perception", "perception_pos_mm",
                 "perception_yaw_deg", "plant", "success", "reason", "metrics", "applicable",
                 "error", "wall_s"]

#: Columns of :func:`summarize`, in order.
SUMMARY_COLUMNS = ["skill", "method", "trials", "successes", "rate", "ci_low", "ci_high",
                   "failures", "errors"]

NAN = float("nan")


def wilson_interval(successes: int, trials: int, confidence: float = 0.95) -> tuple[float, float]:
    """Wilson score interval of a binomial proportion ``successes / trials``.

    With ``p = k/n`` and ``z`` the two-sided normal quantile of ``confidence``:
    ``(p + z^2/2n +- z sqrt(p(1-p)/n + z^2/4n^2)) / (1 + z^2/n)``. Unlike the normal
    approximation it stays inside [0, 1] and is not degenerate at 0/n or n/n
    (e.g. 9/10 -> [0.596, 0.982], 0/10 -> [0, 0.278]). ``(nan, nan)`` for ``trials == 0``.
    """
    k, n = int(successes), int(trials)
    if not 0 <= k <= n:
        raise ValueError(f"need 0 <= successes <= trials, got {k}/{n}")
    if n == 0:
        return float("nan"), float("nan")
    z = NormalDist().inv_cdf(0.5 + confidence / 2.0)
    p = k / n
    denom = 1.0 + z * z / n
    centre = (p + z * z / (2 * n)) / denom
    half = z * math.sqrt(p * (1.0 - p) / n + z * z / (4 * n * n)) / denom
    # at k = 0 (k = n) the lower (upper) end is exactly 0 (1) but for rounding
    lo = 0.0 if k == 0 else max(0.0, centre - half)
    hi = 1.0 if k == n else min(1.0, centre + half)
    return lo, hi


def _missing(v) -> bool:
    """None, a float NaN or pandas' NA (what pandas counts as missing in a row)."""
    return (v is None or (isinstance(v, float) and math.isnan(v))
            or type(v).__name__ == "NAType")


def _text(v) -> str:
    return "" if _missing(v) else str(v)


def summarize(rows: Iterable[Mapping], confidence: float = 0.95) -> list[dict]:
    """Successes/trials per (skill, method) of per-trial rows, with Wilson intervals.

    ``rows``: dicts with at least ``skill, method, success`` (and optionally ``reason``,
    ``applicable``, ``error``), e.g. the rows of a sweep's CSV. Returns one row per
    (skill, method) (:data:`SUMMARY_COLUMNS`), in order of first appearance, with ``trials``
    (trials that ran to a verdict), ``successes``, ``rate``, ``ci_low``, ``ci_high``,
    ``failures`` (``reason:count;...`` of unsuccessful trials) and ``errors`` (trials that
    raised; not counted in ``trials``). A method that does not apply to a skill gets
    ``successes`` None, NaN rate and interval and failures ``N/A``.
    """
    groups: dict[tuple, list[Mapping]] = {}
    for r in rows:
        if _missing(r["skill"]) or _missing(r["method"]):
            continue  # a row without its cell belongs to no group
        groups.setdefault((r["skill"], r["method"]), []).append(r)
    out = []
    for (skill, method), g in groups.items():
        applicable = [bool(r.get("applicable", True)) for r in g]
        errored = [len(_text(r.get("error"))) > 0 for r in g]
        ran = [r for r, a, e in zip(g, applicable, errored, strict=True) if a and not e]
        n_err = sum(errored)
        if not any(applicable):
            out.append({"skill": skill, "method": method, "trials": len(g), "successes": None,
                        "rate": NAN, "ci_low": NAN, "ci_high": NAN, "failures": "N/A",
                        "errors": n_err})
            continue
        ok = [bool(r["success"]) for r in ran]
        k, n = sum(ok), len(ran)
        lo, hi = wilson_interval(k, n, confidence)
        fails = Counter(str(r.get("reason", "failed")) for r, s in zip(ran, ok, strict=True)
                        if not s)
        out.append({"skill": skill, "method": method, "trials": n, "successes": k,
                    "rate": k / n if n else NAN, "ci_low": lo, "ci_high": hi,
                    "failures": ";".join(f"{r}:{c}" for r, c in sorted(fails.items())),
                    "errors": n_err})
    return out


# ---------------------------------------------------------------------------------------------
# JSON and files
# ---------------------------------------------------------------------------------------------
def json_default(x):
    """``default=`` of :func:`json.dumps`: numpy scalars/arrays as ``.tolist()`` (``.item()``),
    anything else as text."""
    if hasattr(x, "tolist"):
        return x.tolist()
    return str(x)


def json_value(x):
    """A value for a JSON record: NaN and pandas' NA as None, numpy scalars as Python ones."""
    if isinstance(x, float) and math.isnan(x):
        return None
    if x is not None and type(x).__name__ == "NAType":
        return None
    return x.item() if hasattr(x, "item") else x


def metrics_json(metrics: Mapping) -> str:
    """A trial's metrics as the JSON text of the CSV's ``metrics`` column (sorted keys)."""
    return json.dumps(metrics, sort_keys=True, default=json_default)


def _column_kind(values: list, nullable_int: bool) -> str:
    """The type pandas gives a column of these Python values: ``bool``, ``int``, ``float``,
    ``Int64`` (nullable integers, when asked for) or ``object``."""
    present = [v for v in values if not _missing(v)]
    if not present:
        return "object"
    if all(isinstance(v, bool) for v in present):
        return "bool"  # with missing values pandas keeps them as objects: same text
    if any(isinstance(v, bool) or not isinstance(v, numbers.Real) for v in present):
        return "object"
    if all(isinstance(v, numbers.Integral) for v in present):
        if nullable_int or len(present) == len(values):
            return "int"
        return "float"  # integers with a missing value become floats
    return "float"


def _cell(v, kind: str) -> str:
    if _missing(v):
        return ""
    if kind == "float":
        return repr(float(v))
    if kind == "int":
        return str(int(v))
    return str(v)


def csv_text(rows: Sequence[Mapping], columns: Sequence[str] | None = None,
             nullable_int: Sequence[str] = ()) -> str:
    """The CSV text of ``rows`` (one line per dict; a missing key is an empty cell), in the
    format of ``pandas.DataFrame(rows, columns=columns).to_csv(index=False)``: the columns in
    the given order (default: the keys in order of first appearance), ``True``/``False``, floats
    as their shortest ``repr``, an integer column with an empty cell written as floats unless it
    is listed in ``nullable_int`` (pandas' ``Int64``), quotes only where needed, ``\n`` line
    ends."""
    if columns is None:
        columns = list(dict.fromkeys(k for r in rows for k in r))
    kinds = {c: _column_kind([r.get(c) for r in rows], c in nullable_int) for c in columns}
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(columns)
    w.writerows([_cell(r.get(c), kinds[c]) for c in columns] for r in rows)
    return buf.getvalue()


def read_csv_rows(path: str | Path, types: Mapping[str, Callable[[str], object]] | None = None
                  ) -> tuple[list[str], list[dict]]:
    """``(columns, rows)`` of a CSV file: every cell as text, except the columns of ``types``
    (column -> parser of the cell's text, e.g. :func:`parse_float`)."""
    types = dict(types or {})
    with open(path, newline="") as fh:
        reader = csv.reader(fh)
        try:
            columns = next(reader)
        except StopIteration:
            return [], []
        rows = []
        for line in reader:
            r = dict(zip(columns, line, strict=True))
            for c, parse in types.items():
                if c in r:
                    r[c] = parse(r[c])
            rows.append(r)
    return columns, rows


def parse_float(text: str) -> float:
    """A float cell (NaN for an empty or non-numeric one)."""
    try:
        return float(text)
    except ValueError:
        return NAN


def parse_bool(text: str) -> bool:
    """A ``True``/``False`` cell."""
    return text == "True"


def parse_metrics(text: str) -> dict:
    """The JSON of a ``metrics`` cell (``{}`` when empty)."""
    return json.loads(text) if text else {}


def format_table(rows: Sequence[Mapping], columns: Sequence[str] | None = None) -> str:
    """Plain-text table of ``rows`` for a terminal: right-aligned columns, floats to 4 digits,
    NaN and None as ``nan`` / ``-``."""
    if columns is None:
        columns = list(dict.fromkeys(k for r in rows for k in r))

    def fmt(v) -> str:
        if v is None:
            return "-"
        if isinstance(v, float):
            return "nan" if math.isnan(v) else f"{v:.4g}"
        return str(v)

    cells = [[fmt(r.get(c)) for c in columns] for r in rows]
    width = [max([len(c), *(len(row[i]) for row in cells)]) for i, c in enumerate(columns)]
    lines = [" ".join(c.rjust(w) for c, w in zip(columns, width, strict=True))]
    lines += [" ".join(v.rjust(w) for v, w in zip(row, width, strict=True)) for row in cells]
    return "\n".join(lines)


# ---------------------------------------------------------------------------------------------
# The runner
# ---------------------------------------------------------------------------------------------
def perception_fields(record: Mapping) -> dict:
    """The perception columns of a trial's CSV row from its :func:`lfd.eval.trials.run_trial`
    record: the level and the trial's mean frame errors (NaN where the trial did not run)."""
    p = record.get("perception", {})
    return {"perception": p.get("level", ""),
            "perception_pos_mm": round(p["perception_pos_mm"], 4) if "perception_pos_mm" in p
            else NAN,
            "perception_yaw_deg": round(p["perception_yaw_deg"], 4) if "perception_yaw_deg" in p
            else NAN}


def sweep_trial(spec: dict) -> dict:
    """One trial of a sweep from its spec (``skill``, ``method``, ``trial``, ``seed``, optional
    ``perception``, default :data:`lfd.sim.tasks.params.DEFAULT_PERCEPTION`, optional ``plant``,
    default :data:`lfd.sim.tasks.params.DEFAULT_PLANT`): runs
    :func:`lfd.eval.trials.run_trial` and returns the CSV row (metrics as JSON text)."""
    from lfd.eval import trials  # deferred: trials -> ablations -> this runner

    r = trials.run_trial(spec["skill"], spec["method"], spec["seed"],
                         perception=spec.get("perception", DEFAULT_PERCEPTION),
                         plant=spec.get("plant", DEFAULT_PLANT))
    return {"skill": spec["skill"], "method": spec["method"], "trial": spec["trial"],
            "seed": spec["seed"], **perception_fields(r), "plant": r.get("plant", ""),
            "success": bool(r["success"]), "reason": r["reason"],
            "metrics": metrics_json(r["metrics"]),
            "applicable": bool(r.get("applicable", True)), "error": "",
            "wall_s": round(r["build_s"] + r["run_s"], 4)}


def error_row(err: TrialError, **fields) -> dict:
    """The CSV row of a trial that raised: its spec, ``fields``, failed with reason ``error``
    and ``Type: message`` in ``error``, NaN ``wall_s``."""
    return {**err.spec, **fields, "success": False, "reason": "error", "metrics": "{}",
            "applicable": True, "error": f"{err.exc_type}: {err.message}", "wall_s": NAN}


def trial_frame(out: Sequence, cells: Sequence[tuple[str, str]]) -> list[dict]:
    """Per-trial rows (:data:`TRIAL_COLUMNS`) of the records ``out`` of
    :func:`lfd.eval.parallel.map_trials` (``on_error="return"``): a
    :class:`~lfd.eval.parallel.TrialError` becomes a failed row (:func:`error_row`); rows in the
    order of ``cells`` ((skill, method) pairs), then trial, whatever order the jobs were laid
    out in."""
    rows = [error_row(r) if isinstance(r, TrialError) else r for r in out]
    rows = [{c: r.get(c, NAN) for c in TRIAL_COLUMNS} for r in rows]
    order = {c: k for k, c in enumerate(cells)}
    return sorted(rows, key=lambda r: (order[(r["skill"], r["method"])], r["trial"]))


def backend_name(n_jobs: int, scheduler) -> str:
    """How the trials ran: ``dask:ADDRESS``, ``joblib:n_jobs=J`` or ``in-process``."""
    if scheduler is not None:
        return f"dask:{getattr(scheduler, 'scheduler_address', scheduler)}"
    return f"joblib:n_jobs={n_jobs}" if n_jobs != 1 else "in-process"


def sweep_record(name: str, summary: Sequence[Mapping], params: Mapping, command: str,
                 wall_s: float, backend: str, errors: int, *, stamp: Mapping,
                 timings: Mapping | None = None, counts: Mapping | None = None,
                 extra: Mapping | None = None) -> dict:
    """The JSON record of a sweep, in this order: ``name``, ``summary`` (NaN as null),
    ``params`` (the sweep's own parameters), ``provenance`` (``stamp``, the block of
    :func:`lfd.provenance.stamp`), ``command``, ``wall_s``, ``timings``, ``backend``,
    ``errors``, ``counts``, ``extra``."""
    return {
        "name": name,
        "summary": [{k: json_value(v) for k, v in row.items()} for row in summary],
        **params,
        "provenance": dict(stamp),
        "command": command, "wall_s": round(wall_s, 3), **(timings or {}),
        "backend": backend, "errors": int(errors), **(counts or {}),
        **(extra or {}),
    }


def stamp_after(block: Mapping) -> dict:
    """``block`` (of :func:`lfd.provenance.stamp`, made before the trials) checked after them:
    unchanged if :func:`lfd.provenance.results_hash` is still the same, else with
    ``results_hash`` None and a ``note``: the code or the demonstrations changed while the
    trials ran, so no single state of lfd computed them."""
    now = provenance.results_hash()
    if now == block["results_hash"]:
        return dict(block)
    return {**block, "results_hash": None,
            "note": f"lfd changed while the trials ran (results hash {block['results_hash']} "
                    f"at the start, {now} at the end)"}


@dataclass
class SweepResult:
    """What :func:`run_cells` ran and wrote: the ``summary`` rows, the per-trial ``rows``, the
    JSON ``record``, the raw ``results`` of :func:`~lfd.eval.parallel.map_trials` and the
    ``failures`` among them."""

    summary: list[dict]
    rows: list[dict]
    record: dict
    results: list = field(repr=False)
    failures: list[TrialError] = field(default_factory=list)


def journal_stamp(journal: Path, block: Mapping, resume: bool) -> Path:
    """Keep the results hash of a journalled run beside its ``journal`` (one JSON line in
    ``<journal stem>.provenance.partial.jsonl``), or check it on ``resume``: a journal whose
    hash is missing or differs from ``block["results_hash"]`` (made by
    :func:`lfd.provenance.stamp` now) raises :class:`lfd.eval.journal.ResumeError`. A new run
    leaves an existing journal (and its hash) alone: :class:`~lfd.eval.journal.TrialJournal`
    refuses it. Returns the path of the hash file."""
    side = journal.with_name(journal.name.replace(".partial.jsonl", ".provenance.partial.jsonl"))
    if resume and journal.exists():
        try:
            then = json.loads(side.read_text()).get("results_hash")
        except (OSError, ValueError, AttributeError):
            then = None
        if then != block["results_hash"]:
            raise ResumeError(
                f"{journal} holds trials computed with "
                + (f"results hash {then[:12]}" if then else "no recorded results hash")
                + f", lfd now gives {block['results_hash'][:12]}: they cannot be resumed as "
                  "this code's; delete the journal and run afresh")
    elif not journal.exists():
        journal.parent.mkdir(parents=True, exist_ok=True)
        write_atomic(side, json.dumps({"results_hash": block["results_hash"]}) + "\n")
    return side


def map_journalled(fn: Callable[[dict], object], specs: Sequence[dict], journal: Path | None,
                   *, resume: bool = False, **backend) -> list:
    """:func:`lfd.eval.parallel.map_trials` (``on_error="return"``) with an optional journal
    (:class:`lfd.eval.journal.TrialJournal` at ``journal``): the trials it holds are taken from
    it, the others run and are appended to it as they finish. The journal is left in place;
    the caller removes it once its outputs are written."""
    if journal is None:
        return map_trials(fn, specs, on_error="return", **backend)
    with TrialJournal(journal, specs, resume=resume) as jr:
        resumed = dict(jr.done)
        pending = jr.pending
        new = map_trials(fn, [specs[i] for i in pending], on_error="return",
                         on_result=lambda k, r: jr.append(pending[k], r), **backend)
    out: list = [None] * len(specs)
    for i, r in resumed.items():
        out[i] = r
    for k, i in enumerate(pending):
        out[i] = new[k]
    return out


def run_cells(name: str, trial_fn: Callable[[dict], dict], specs: Sequence[dict], *,
              columns: Sequence[str], params: Mapping, command: str,
              results_dir: str | Path | None = None, n_jobs: int = -1, scheduler=None,
              progress: bool = True, on_error: str = "raise",
              error_fields: Callable[[dict], dict] | None = None,
              cells: Sequence[tuple[str, str]] | None = None,
              summarize_rows: Callable[[list[dict]], list[dict]] = summarize,
              timings: Callable[[list[dict]], dict] | None = None,
              counts: Mapping | None = None,
              extra: Callable[[list[dict]], dict] | None = None,
              extra_files: Mapping[str, tuple[list[dict], Sequence[str]]] | None = None,
              journal: bool = False, resume: bool = False, seed_drawn: str | None = None,
              ) -> SweepResult:
    """Run the trials of a sweep and keep its files (the one runner; see the module docstring).

    Parameters
    ----------
    name
        File stem: writes ``<results_dir>/<name>.csv`` and ``<name>.json``.
    trial_fn, specs
        A picklable function of one spec returning the trial's CSV row, and the specs (dicts
        with at least ``skill``, ``method``, ``trial``, ``seed``: one per cell and trial).
    columns
        Columns of the per-trial CSV, in order.
    params, command
        The sweep's parameters (first fields of the record; ``seed``, the base seed, is
        required) and the command that reruns it.
    results_dir
        Directory of the files (default :data:`DEFAULT_DIR`); created if needed.
    n_jobs, scheduler, progress
        Backend of :func:`lfd.eval.parallel.map_trials`. Rows are the same on every backend.
    on_error
        A trial that raises is written as a row with reason ``error`` (:func:`error_row`, plus
        ``error_fields(spec)``) and the files are written in any case; then ``"raise"`` raises
        :class:`lfd.eval.parallel.TrialsFailed` naming each failed trial, ``"keep"`` returns.
    cells
        If given, the rows are ordered by these (skill, method) cells, then trial
        (:func:`trial_frame`); else in the order of the specs.
    summarize_rows
        The summary of the rows (default :func:`summarize`).
    timings, counts, extra
        Further fields of the record (:func:`sweep_record`): ``timings(rows)`` after
        ``wall_s``, ``counts`` after ``errors``, ``extra(rows)`` after ``created``.
    extra_files
        Further CSV files to write with the sweep: file name -> (rows, columns).
    journal, resume
        ``journal``: append every finished trial to ``<name>.csv.partial.jsonl`` as it
        completes (:mod:`lfd.eval.journal`; removed once the sweep has finished without
        errors), so that an interruption loses nothing; ``resume``: continue such a journal
        (the trials in it are not run again, and the files are exactly those of an
        uninterrupted run). An existing journal without ``resume`` is refused.
    seed_drawn
        The date (``YYYY-MM-DD``) the base seed was drawn, for a reported sweep; ``None``: a
        tuning sweep (:func:`lfd.provenance.stamp`, which refuses a tuning seed with a date).
    """
    if on_error not in ("raise", "keep"):
        raise ValueError(f"on_error must be 'raise' or 'keep', not {on_error!r}")
    if "seed" not in params:
        raise ValueError("params must hold the sweep's base seed 'seed'")
    results_dir = DEFAULT_DIR if results_dir is None else Path(results_dir)
    block = provenance.stamp(params["seed"], seed_drawn)
    jpath = journal_path(results_dir / f"{name}.csv") if journal else None
    side = journal_stamp(jpath, block, resume) if jpath is not None else None
    t0 = time.perf_counter()
    out = map_journalled(trial_fn, list(specs), jpath, resume=resume, n_jobs=n_jobs,
                         scheduler=scheduler, progress=progress, desc=name)
    wall = time.perf_counter() - t0
    failures = [r for r in out if isinstance(r, TrialError)]
    if cells is not None:
        rows = trial_frame(out, cells)
    else:
        rows = [error_row(r, **(error_fields(r.spec) if error_fields else {}))
                if isinstance(r, TrialError) else r for r in out]
    rows = [{c: r.get(c, NAN) for c in columns} for r in rows]
    summary = summarize_rows(rows)
    record = sweep_record(name, summary, params, command, wall, backend_name(n_jobs, scheduler),
                          len(failures), stamp=stamp_after(block),
                          timings=timings(rows) if timings else None,
                          counts=counts, extra=extra(rows) if extra else None)
    results_dir.mkdir(parents=True, exist_ok=True)
    write_atomic(results_dir / f"{name}.csv", csv_text(rows, columns))
    for fname, (frows, fcols) in (extra_files or {}).items():
        write_atomic(results_dir / fname, csv_text(frows, fcols))
    write_atomic(results_dir / f"{name}.json", json.dumps(record, indent=2) + "\n")
    if jpath is not None and not failures:
        jpath.unlink(missing_ok=True)
        side.unlink(missing_ok=True)
    if failures and on_error == "raise":
        raise TrialsFailed(out, failures)
    return SweepResult(summary, rows, record, out, failures)


# ---------------------------------------------------------------------------------------------
# The sweep of skills x methods
# ---------------------------------------------------------------------------------------------
def seed_args(seed: int, seed_drawn: str | None) -> list[str]:
    """The seed options of a sweep's rerun command: ``--seed S --seed-drawn DATE`` for a
    reported sweep, ``--seed S --tuning`` for a tuning one (the CLI refuses a sweep that is
    neither)."""
    tail = ["--seed-drawn", str(seed_drawn)] if seed_drawn is not None else ["--tuning"]
    return ["--seed", str(int(seed)), *tail]


def _command(name, skills, methods, trials, seed, results_dir, seed_drawn=None,
             perception=DEFAULT_PERCEPTION, plant=DEFAULT_PLANT) -> str:
    args = ["lfd", "sweep", "trials", "--name", name, "--skills", ",".join(skills),
            "--methods", ",".join(methods), "--trials", str(trials),
            *seed_args(seed, seed_drawn), "--perception", perception]
    if plant != DEFAULT_PLANT:  # the JSON's params record it always
        args += ["--plant", plant]
    if Path(results_dir) != DEFAULT_DIR:
        args += ["--dir", str(results_dir)]
    return shlex.join(args)


def sweep_command(name: str, skills: Sequence[str], methods: Sequence[str], trials: int,
                  seed: int = 0, results_dir: str | Path | None = None,
                  seed_drawn: str | None = None, perception: str = DEFAULT_PERCEPTION,
                  plant: str = DEFAULT_PLANT) -> str:
    """The command line (run from the repository root) that :func:`run_sweep` records for these
    arguments: ``lfd sweep trials --name NAME --skills ... --methods ... --trials N --seed S``
    and ``--seed-drawn DATE`` or ``--tuning`` (:func:`seed_args`), ``--perception LEVEL``,
    ``--plant LEVEL`` (unless the default: the JSON's ``params`` always record it), plus
    ``--dir DIR`` unless it is :data:`DEFAULT_DIR`."""
    return _command(name, list(skills), list(methods), int(trials), int(seed),
                    DEFAULT_DIR if results_dir is None else results_dir, seed_drawn, perception,
                    plant)


def run_sweep(name: str, skills: Sequence[str], methods: Sequence[str], trials: int,
              seed: int = 0, *, n_jobs: int = -1, scheduler=None, progress: bool = True,
              results_dir: str | Path | None = None, on_error: str = "raise",
              journal: bool = False, resume: bool = False, seed_drawn: str | None = None,
              perception: str = DEFAULT_PERCEPTION,
              plant: str = DEFAULT_PLANT) -> tuple[list[dict], list[dict]]:
    """Run ``trials`` seeded trials of every skill x method and keep the results (see the module
    docstring); every method is given the frames of the ``perception`` level and runs on the
    robot of the ``plant`` level (both recorded in the JSON's ``params``).

    Parameters
    ----------
    name
        File stem: writes ``<results_dir>/<name>.csv`` and ``<name>.json``.
    skills, methods
        Skills (``["all"]`` for all of :data:`lfd.sim.tasks.SKILLS`) and registered methods.
    trials, seed
        Trials per (skill, method) and the base seed.
    n_jobs, scheduler, progress
        Backend of :func:`lfd.eval.parallel.map_trials` (default: all local cores). Rows are the
        same on every backend.
    results_dir
        Directory of the files (default :data:`DEFAULT_DIR`); created if needed.
    on_error
        As for :func:`run_cells`: a trial that raises is a row with reason ``error`` (counted in
        the summary's ``errors``, not in ``trials``); ``"raise"`` (default) raises
        :class:`lfd.eval.parallel.TrialsFailed` after the files are written, ``"keep"`` returns.
    journal, resume
        As for :func:`run_cells`: journal every finished trial; continue a journal.
    seed_drawn
        As for :func:`run_cells`: the date the base seed was drawn (a reported sweep), or
        ``None`` (a tuning sweep).

    Returns
    -------
    (summary, rows)
        :func:`summarize` of the per-trial rows, and those rows (:data:`TRIAL_COLUMNS`).
    """
    from lfd.eval import trials as tr  # deferred: trials -> ablations -> this runner

    if on_error not in ("raise", "keep"):
        raise ValueError(f"on_error must be 'raise' or 'keep', not {on_error!r}")
    skills, methods = tr.resolve_names(skills, methods)
    results_dir = DEFAULT_DIR if results_dir is None else Path(results_dir)
    level = perception_level(perception).name
    plant = plant_level(plant).name
    specs = [{"skill": s, "method": m, "trial": i, "seed": tr.trial_seed(seed, i),
              "perception": level, "plant": plant}
             for s in skills for i in range(int(trials)) for m in methods]
    import lfd.eval.sweeps as this  # deferred: picklable by reference even when run as __main__

    res = run_cells(name, this.sweep_trial, specs, columns=TRIAL_COLUMNS,
                    params={"seed": int(seed), "skills": skills, "methods": methods,
                            "trials": int(trials), "perception": level, "plant": plant},
                    command=_command(name, skills, methods, trials, seed, results_dir,
                                     seed_drawn, level, plant),
                    results_dir=results_dir, n_jobs=n_jobs, scheduler=scheduler,
                    progress=progress, on_error=on_error,
                    cells=[(s, m) for s in skills for m in methods],
                    journal=journal, resume=resume, seed_drawn=seed_drawn)
    return res.summary, res.rows


#: Parsers of the typed columns of a sweep's CSV (:func:`load_sweep`).
TRIAL_TYPES: dict[str, Callable[[str], object]] = {
    "trial": int, "seed": int, "success": parse_bool, "applicable": parse_bool,
    "metrics": parse_metrics, "wall_s": parse_float}


def load_sweep(name: str, results_dir: str | Path | None = None) -> tuple[list[dict], dict]:
    """Read a sweep written by :func:`run_sweep`: ``(rows, record)``; ``trial``, ``seed`` as
    integers, ``success``, ``applicable`` as booleans, ``metrics`` parsed back from JSON,
    ``wall_s`` as a float (NaN where empty), every other cell as text."""
    d = DEFAULT_DIR if results_dir is None else Path(results_dir)
    _, rows = read_csv_rows(d / f"{name}.csv", TRIAL_TYPES)
    meta = json.loads((d / f"{name}.json").read_text())
    return rows, meta
