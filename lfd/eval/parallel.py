"""Map a trial function over trial specs: in-process, on local cores (joblib) or on a Dask cluster.

:func:`map_trials` is the one entry point. Every backend calls ``fn(spec)`` once per spec and
returns the results **in the order of the specs**, so the output depends only on ``fn`` and the
specs, never on the backend, the number of workers or the completion order. This holds as long
as ``fn`` derives all its randomness from the spec (a seed in it), which is how
:mod:`lfd.eval.trials` builds its trials: trial ``i`` of a run with seed ``S`` has the seed
``trial_seed(S, i)`` whatever process runs it.

Backends:

* ``n_jobs=1`` (and no scheduler): a plain loop in this process, in the order of the specs.
* ``n_jobs=-1`` (the default) or ``n_jobs=J > 1``: joblib's process pool (loky) on the local
  cores (``-1`` = all cores, ``-2`` = all but one, as in joblib).
* ``scheduler=ADDRESS`` (e.g. ``"tcp://10.0.0.5:8786"``), a ``dask.distributed.Client`` or a
  cluster object with a ``scheduler_address`` (e.g. ``LocalCluster``): one Dask task per spec
  on that cluster; ``n_jobs`` is then ignored. A client created here from an address is closed
  on return; a client passed in is left open.

A tqdm progress bar counts finished trials in every backend (``progress=False`` hides it).

Errors. An exception inside ``fn`` does not stop the others: each call runs inside a guard that
turns the exception into a :class:`TrialError` carrying the trial's index, its spec (so the
report names the skill, method and seed of the trial) and the formatted traceback from the
worker. A worker lost during a run (killed process, lost Dask worker) is reported the same way
for the trials it took down. After all trials have run:

* ``on_error="raise"`` (default): if any trial failed, :class:`TrialsFailed` is raised; its
  message summarises every failed trial with its spec, and it carries ``.results`` (the full
  list in spec order, with the :class:`TrialError` at each failed position) and ``.failures``
  (the errors only), so that no finished result is lost.
* ``on_error="return"``: the list is returned as is; failed trials are flagged by a
  :class:`TrialError` in their position (test with ``isinstance(r, TrialError)``).

``fn`` must be picklable for the process backends: a module-level function of an importable
module (or a ``functools.partial`` of one). Results travel back by pickle too.
"""

from __future__ import annotations

import functools
import traceback
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

from joblib import Parallel, delayed
from tqdm import tqdm  # std: no ipywidgets warning in notebook kernels

__all__ = ["map_trials", "TrialError", "TrialsFailed", "describe_spec"]

#: Keys of a dict spec that identify a trial in error reports, in this order.
SPEC_KEYS = ("skill", "method", "methods", "trial", "seed")


def describe_spec(spec: Any) -> str:
    """Short text naming a trial: ``skill=..., method=..., seed=...`` for a dict spec holding
    those keys (:data:`SPEC_KEYS`), else the spec's ``repr``."""
    if isinstance(spec, dict):
        parts = [f"{k}={spec[k]!r}" if isinstance(spec[k], str) else f"{k}={spec[k]}"
                 for k in SPEC_KEYS if k in spec]
        if parts:
            return ", ".join(parts)
    return repr(spec)


@dataclass(frozen=True)
class TrialError:
    """A trial whose function raised: where it was, what it was, and the worker's traceback."""

    index: int
    spec: Any
    exc_type: str
    message: str
    traceback: str = ""

    def __str__(self) -> str:
        return f"trial {self.index} ({describe_spec(self.spec)}): {self.exc_type}: {self.message}"


class TrialsFailed(RuntimeError):
    """Raised by :func:`map_trials` (``on_error="raise"``) after all trials ran, if some failed.

    ``results``: every result in spec order, a :class:`TrialError` where a trial failed;
    ``failures``: the :class:`TrialError` objects, in spec order.
    """

    def __init__(self, results: list, failures: list[TrialError]):
        self.results = results
        self.failures = failures
        lines = [f"{len(failures)} of {len(results)} trials failed:"]
        lines += [f"  {f}" for f in failures[:20]]
        if len(failures) > 20:
            lines.append(f"  ... and {len(failures) - 20} more")
        if failures and failures[0].traceback:
            lines += ["first failure's traceback (from its worker):",
                      failures[0].traceback.rstrip()]
        super().__init__("\n".join(lines))


def _guarded(fn: Callable[[Any], Any], index: int, spec: Any) -> tuple[int, bool, Any]:
    """Run ``fn(spec)`` and return ``(index, ok, result or TrialError)``; never raises for an
    ``Exception`` in ``fn`` (the worker keeps going and the error travels back as text)."""
    try:
        return index, True, fn(spec)
    except Exception as e:  # noqa: BLE001 - reported to the caller with the spec
        return index, False, TrialError(index, spec, type(e).__name__, str(e),
                                        traceback.format_exc())


def _lost(index: int, spec: Any, e: BaseException) -> TrialError:
    """A :class:`TrialError` for a trial that never returned (its worker or task was lost)."""
    return TrialError(index, spec, type(e).__name__, f"trial did not return: {e}",
                      "".join(traceback.format_exception(e)))


def _run_local(fn, specs, n_jobs, bar, done) -> list:
    """In-process (``n_jobs == 1``) or joblib (loky) backend; returns guarded outcomes in order,
    calling ``done(outcome)`` in this process as each one arrives."""
    out: list = [None] * len(specs)
    if n_jobs == 1:
        for i, s in enumerate(specs):
            out[i] = _guarded(fn, i, s)
            done(out[i])
            bar.update()
        return out
    par = Parallel(n_jobs=n_jobs, return_as="generator_unordered")
    try:
        for i, ok, value in par(delayed(_guarded)(fn, i, s) for i, s in enumerate(specs)):
            out[i] = (i, ok, value)
            done(out[i])
            bar.update()
    except Exception as e:  # a worker crashed: joblib abandons the remaining trials
        for i, s in enumerate(specs):
            if out[i] is None:
                out[i] = (i, False, _lost(i, s, e))
        bar.update(len(specs) - bar.n)
    return out


def _client(scheduler):
    """``(client, owned)`` for an address, a Client, or a cluster with ``scheduler_address``."""
    from dask.distributed import Client  # deferred: Dask starts up slowly; only for a cluster

    if isinstance(scheduler, Client):
        return scheduler, False
    address = getattr(scheduler, "scheduler_address", scheduler)
    return Client(address), True


def _run_dask(fn, specs, scheduler, bar, done) -> list:
    """Dask backend: one task per spec; returns guarded outcomes in order, calling
    ``done(outcome)`` as each one arrives."""
    from dask.distributed import as_completed  # deferred: Dask starts slowly; only for a cluster

    client, owned = _client(scheduler)
    try:
        futures = client.map(functools.partial(_guarded, fn), range(len(specs)), list(specs),
                             pure=False)
        index = {f.key: i for i, f in enumerate(futures)}
        out: list = [None] * len(specs)
        for fut in as_completed(futures):
            i = index[fut.key]
            try:
                out[i] = fut.result()
            except Exception as e:  # task lost (e.g. KilledWorker) or result not picklable
                out[i] = (i, False, _lost(i, specs[i], e))
            done(out[i])
            bar.update()
        return out
    finally:
        if owned:
            client.close()


def map_trials(fn: Callable[[Any], Any], specs: Sequence[Any], *, n_jobs: int = -1,
               scheduler: Any = None, progress: bool = True, desc: str = "trials",
               on_error: str = "raise",
               on_result: Callable[[int, Any], None] | None = None) -> list:
    """Return ``[fn(spec) for spec in specs]``, computed on the chosen backend.

    Parameters
    ----------
    fn
        Picklable function of one spec (see the module docstring).
    specs
        The trial specs, e.g. dicts with ``skill``, ``method``, ``seed`` (used in error
        reports by :func:`describe_spec`).
    n_jobs
        Local backend when ``scheduler`` is None: ``1`` runs in this process in order;
        ``-1`` (default) all local cores; ``J > 1`` J worker processes (joblib).
    scheduler
        Dask scheduler address, ``Client`` or cluster; when given, the trials run there.
    progress
        Show a tqdm progress bar (label ``desc``).
    on_error
        ``"raise"``: raise :class:`TrialsFailed` after all trials if any failed (the
        exception keeps all results); ``"return"``: return failed trials as
        :class:`TrialError` in their position.
    on_result
        Called in this process as ``on_result(index, result)`` for each trial that finished
        without error, as it arrives (completion order): e.g. to append it to a journal
        (:mod:`lfd.eval.journal`), so that an interruption loses no finished trial.

    Returns
    -------
    list
        One result per spec, in the order of ``specs``.
    """
    if on_error not in ("raise", "return"):
        raise ValueError(f"on_error must be 'raise' or 'return', not {on_error!r}")
    if scheduler is None and (not isinstance(n_jobs, int) or n_jobs == 0):
        raise ValueError(f"n_jobs must be a nonzero integer, not {n_jobs!r}")
    specs = list(specs)

    def done(outcome) -> None:
        i, ok, value = outcome
        if ok and on_result is not None:
            on_result(i, value)

    with tqdm(total=len(specs), desc=desc, disable=not progress) as bar:
        if scheduler is not None:
            outcomes = _run_dask(fn, specs, scheduler, bar, done)
        else:
            outcomes = _run_local(fn, specs, n_jobs, bar, done)
    results = [value for _, _, value in outcomes]
    failures = [value for _, ok, value in outcomes if not ok]
    if failures and on_error == "raise":
        raise TrialsFailed(results, failures)
    return results
