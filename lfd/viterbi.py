"""Most likely component sequence of an HSMM with missing observations (paper Sec. III-B, eq. 2).

The problem
-----------
An HSMM with ``K`` components moves through *segments*: it enters component ``k``, stays there
for ``d`` steps, with ``d`` drawn from the duration distribution ``p_k(d)``, then jumps to a
*different* component ``h != k`` with probability ``a_kh`` (no self-transitions: staying is
what the duration models). The first segment starts in ``k`` with probability ``pi_k``.
Each step ``l`` emits an observation with density ``b_k(xi_l)``.

For motion generation (paper Sec. III-B and IV-B) we want the sequence ``s* = (s_1 .. s_T)``
over a horizon of ``T`` steps that maximises the joint probability, given the observations
``xi_1 .. xi_t`` of the past (``t`` may be 0, e.g. at the initial synthesis) and, optionally, a
desired final observation ``xi_T``. Steps ``t+1 .. T-1`` are unobserved: ``b~ = 1`` there.

The score of one segmentation ``(k_1, d_1), .., (k_n, d_n)`` with ``d_1 + .. + d_n = T`` is::

    log P = log pi_{k_1} + sum_i log p_{k_i}(d_i) + sum_{i>=2} log a_{k_{i-1} k_i}
            + sum_{l=1..T} log b~_{s_l}(xi_l)                                      (*)

The recursion (paper eq. 2, in log space)
-----------------------------------------
``delta_t(k)`` is the best score of a segmentation of steps ``1..t`` whose last segment is in
component ``k`` and *ends* at step ``t`` (the system is in ``k`` at ``t`` and not at ``t+1``)::

    delta_t(k) = max_{d=1..min(D,t)} [ m_{t-d}(k) + log p_k(d) + sum_{l=t-d+1..t} log b~_k(xi_l) ]

    m_s(k)     = max_{h != k} [ delta_s(h) + log a_hk ]     (best way to *enter* k at step s+1)
    m_0(k)     = log pi_k                                   (the first segment: eq. 2, delta_1)

With ``t = 1`` this is the paper's ``delta_1(k) = b_k(xi_1) pi_k p_k(1)``. The answer is
``max_k delta_T(k)``; backtracking the two maximising arguments (``d`` and ``h``) gives ``s*``.

Implementation notes
--------------------
* **Cost** ``O(T K (K + D))``: ``m_s`` is computed once per step (``O(K^2)``), so the duration
  loop costs ``O(K D)`` per step instead of ``O(K^2 D)`` for the literal eq. 2.
* The sum of log-observations over a segment is a difference of cumulative sums ``C_k(t) -
  C_k(t-d)``. Writing ``g_k(s) = m_s(k) - C_k(s)`` the inner loop becomes a max-plus convolution
  ``delta_t(k) = C_k(t) + max_d [ g_k(t-d) + log p_k(d) ]``, computed with the loop over
  components innermost (contiguous, SIMD-vectorised by LLVM). Observations with
  ``log b = -inf`` (impossible) are kept out of the cumulative sums (which would produce
  ``-inf - -inf = NaN``); instead a segment may not reach back across the last such step.
  Each observed step is first shifted by its maximum over components: every sequence gets the
  same shift, so ``s*`` is unchanged, and the cumulative sums stay small (accuracy).
* The argmaxes are not stored: backtracking recomputes them for the ``n`` segments of ``s*``
  only (``O(n (K + D))``). Ties are broken towards the smallest component index and the
  shortest duration, deterministically.
* The core runs under numba (``cache=True``); the first call in a fresh environment compiles
  (once); ``lfd bench`` times it at the control loop's size.

Modelling choices (tested against the brute force of :mod:`lfd.reference`)
---------------------------------------------------------------------------
* **Durations.** ``p_k(d) = N(d | mu_k^D, sigma_k^D)`` evaluated at the integers ``d = 1..D``
  and normalised to sum to one over ``1..D`` (so it is a proper distribution over the durations
  the recursion can produce; without it, components with short means would be favoured merely
  because less of their Gaussian mass lies in ``d < 1``). ``D = max_duration``, by default
  :func:`default_max_duration` ``= min(T, max(1, ceil(max_k(mu_k + 4 sigma_k))))``.
* **The last segment** ends at step ``T`` and is, by default, a *complete* segment weighted by
  ``p_k(d)`` (``final_segment="complete"``): the horizon ``T`` is the planned end of the skill, so
  the last component should last a plausible time, exactly as the paper's definition of
  ``delta_T`` ("in ``k`` at ``T`` and not at ``T+1``") says. ``final_segment="censored"`` weights
  it by the survival function ``S_k(d) = sum_{d' >= d} p_k(d')`` instead (the segment may go on
  after ``T``), which is the right model when ``T`` is only a look-ahead window.
* **Transitions.** ``log_trans[h, k] = log a_hk`` for ``h != k``; the diagonal is ignored
  (treated as ``-inf``) whatever is passed, and rows need not be normalised: ``a_hk`` enters the
  score as given, so renormalising the off-diagonal of each row is the caller's choice.
  ``log_pi`` is likewise used as given.
* **Observations.** ``log_obs[l-1, k] = log b_k(xi_l)`` for the observed steps ``l = 1..t``;
  ``log_obs_final[k] = log b_k(xi_T)`` for the desired final observation. If ``t == T`` every step
  is observed and ``log_obs_final`` must be ``None`` (a ``ValueError`` otherwise: two
  observations of step ``T`` would be ambiguous). If ``T == 1`` and ``t == 0`` the final
  observation is the observation of step 1.
* ``-inf`` is allowed anywhere (an impossible event); NaN and ``+inf`` are refused.
"""

from __future__ import annotations

import math
from numbers import Integral

import numba
import numpy as np

__all__ = [
    "hsmm_viterbi",
    "sequence_log_prob",
    "segments",
    "log_duration_probs",
    "default_max_duration",
    "DURATION_SIGMAS",
]

#: The default maximum duration covers ``mu + DURATION_SIGMAS * sigma`` of every component.
DURATION_SIGMAS = 4.0

_NEG_INF = -np.inf
_FASTMATH = {"nnan", "nsz", "reassoc", "arcp"}  # no 'ninf': -inf is a legitimate log-probability


# ---------------------------------------------------------------------------------------------
# Duration distributions
# ---------------------------------------------------------------------------------------------
def default_max_duration(dur_mean, dur_std, T: int) -> int:
    """``D = min(T, max(1, ceil(max_k(mu_k + 4 sigma_k))))``: covers each Gaussian to 4 sigma.

    A duration beyond ``mu + 4 sigma`` has probability < 3e-5 relative to the mode, so cutting
    there changes nothing visible, and ``D`` never exceeds the horizon ``T``.
    """
    mu = np.asarray(dur_mean, dtype=float)
    sd = np.asarray(dur_std, dtype=float)
    top = float(np.max(mu + DURATION_SIGMAS * sd))
    return int(min(int(T), max(1, math.ceil(top))))


@numba.njit(cache=True)
def _duration_table(mu, sigma, D, survival):  # pragma: no cover - compiled
    """``lp[d, k] = log p_k(d)`` for ``d = 1..D`` (row 0 is ``-inf``), shape ``(D+1, K)``.

    With ``survival=True`` the log survival ``log S_k(d) = log sum_{d' >= d} p_k(d')`` instead.
    """
    K = mu.shape[0]
    lp = np.empty((D + 1, K))
    for k in range(K):
        lp[0, k] = -np.inf
        top = -np.inf
        for d in range(1, D + 1):
            z = (d - mu[k]) / sigma[k]
            v = -0.5 * z * z
            lp[d, k] = v
            if v > top:
                top = v
        tot = 0.0
        for d in range(1, D + 1):
            tot += math.exp(lp[d, k] - top)
        lognorm = top + math.log(tot)
        for d in range(1, D + 1):
            lp[d, k] -= lognorm
        if survival:
            # S(d) = sum_{d' >= d} p(d'), from the tail, in place (p(d) is read before it is
            # overwritten by S(d); S(1) = 1 up to rounding, clipped to log 1 = 0)
            acc = -np.inf
            for d in range(D, 0, -1):
                a = lp[d, k]
                if acc == -np.inf:
                    acc = a
                else:
                    hi = max(acc, a)
                    acc = hi + math.log(math.exp(acc - hi) + math.exp(a - hi))
                lp[d, k] = min(acc, 0.0)
    return lp


def log_duration_probs(dur_mean, dur_std, max_duration: int, *, survival: bool = False):
    """``log p_k(d)`` for ``d = 1..D`` as an array ``(K, D)`` (column ``d-1`` is duration ``d``).

    ``p_k(d)`` is ``N(d | mu_k, sigma_k)`` at the integers ``1..D``, normalised over ``1..D``.
    With ``survival=True`` returns ``log S_k(d) = log sum_{d'>=d} p_k(d')`` (``S_k(1) = 1``).
    """
    mu, sd = _check_durations(dur_mean, dur_std, None)
    D = _check_max_duration(max_duration)
    return _duration_table(mu, sd, D, bool(survival))[1:].T.copy()


# ---------------------------------------------------------------------------------------------
# Compiled core
# ---------------------------------------------------------------------------------------------
@numba.njit(cache=True)
def _prepare_obs(B):  # pragma: no cover - compiled
    """Shift rows, cumulative sums of the finite log-observations, last ``-inf`` step.

    Returns ``C (T+1, K)``, ``last (T+1, K)`` and the total shift. ``C[t, k]`` is the sum of the
    finite shifted ``log b_k`` over steps ``1..t``; ``last[t, k]`` the last step ``<= t`` with
    ``log b_k = -inf`` (0 if none). The total shift is ``-inf`` if some step is impossible for
    every component.
    """
    T, K = B.shape
    C = np.empty((T + 1, K))
    last = np.empty((T + 1, K), dtype=np.int64)
    for k in range(K):
        C[0, k] = 0.0
        last[0, k] = 0
    shift_total = 0.0
    for t in range(1, T + 1):
        row_max = -np.inf
        for k in range(K):
            if B[t - 1, k] > row_max:
                row_max = B[t - 1, k]
        if row_max == -np.inf:
            shift_total = -np.inf
            row_max = 0.0
        else:
            shift_total += row_max
        for k in range(K):
            v = B[t - 1, k]
            if v == -np.inf:
                C[t, k] = C[t - 1, k]
                last[t, k] = t
            else:
                C[t, k] = C[t - 1, k] + (v - row_max)
                last[t, k] = last[t - 1, k]
    return C, last, shift_total


@numba.njit(cache=True, nogil=True, fastmath=_FASTMATH)
def _forward(log_pi, log_trans, lp, ls, C, last, D):  # pragma: no cover - compiled
    """The recursion of eq. 2. Returns ``delta (T+1, K)`` and ``g (T+1, K)``.

    ``lp[d, k] = log p_k(d)``; ``ls`` is the table used for the segment that ends at ``T`` (``lp``
    itself or the log survival). ``g[s, k] = m_s(k) - C[s, k]`` with ``m_0 = log pi``. The loops
    run over components innermost (contiguous, vectorised by LLVM).
    """
    K = log_pi.shape[0]
    T = C.shape[0] - 1
    delta = np.full((T + 1, K), -np.inf)
    g = np.full((T + 1, K), -np.inf)
    for k in range(K):
        g[0, k] = log_pi[k]
    m = np.empty(K)
    best = np.empty(K)
    dmax = np.empty(K, dtype=np.int64)
    for t in range(1, T + 1):
        tab = ls if t == T else lp
        # delta_t(k) = C_t(k) + max_{d <= dmax_k} [ g_{t-d}(k) + log p_k(d) ]; a segment (t-d, t]
        # may not contain a step with log b_k = -inf, hence dmax_k = min(D, t - last_t(k)).
        for k in range(K):
            best[k] = -np.inf
            dmax[k] = min(D, t - last[t, k])
        for d in range(1, min(D, t) + 1):
            gs = g[t - d]
            td = tab[d]
            for k in range(K):
                v = gs[k] + td[k]
                v = v if d <= dmax[k] else -np.inf
                best[k] = max(best[k], v)
        for k in range(K):
            delta[t, k] = best[k] + C[t, k]
        if t < T:
            # m_t(k) = max_{h != k} delta_t(h) + log a_hk   (the diagonal of log_trans is -inf)
            for k in range(K):
                m[k] = -np.inf
            for h in range(K):
                dh = delta[t, h]
                ah = log_trans[h]
                for k in range(K):
                    m[k] = max(m[k], dh + ah[k])
            for k in range(K):
                g[t, k] = m[k] - C[t, k]
    return delta, g


@numba.njit(cache=True)
def _backtrack(delta, g, log_trans, lp, ls, last, D):  # pragma: no cover - compiled
    """Recompute the maximising ``(d, h)`` of each segment of ``s*``, from ``T`` backwards."""
    T = delta.shape[0] - 1
    K = delta.shape[1]
    s = np.empty(T, dtype=np.int64)
    k = 0
    for j in range(1, K):
        if delta[T, j] > delta[T, k]:
            k = j
    t = T
    while t > 0:
        tab = ls if t == T else lp
        dmax = min(D, t - last[t, k])
        best = -np.inf
        dbest = 1
        for d in range(1, dmax + 1):
            v = g[t - d, k] + tab[d, k]
            if v > best:
                best = v
                dbest = d
        for l in range(t - dbest, t):
            s[l] = k
        t -= dbest
        if t > 0:
            hbest = -1
            vbest = -np.inf
            for h in range(K):
                if h == k:
                    continue
                v = delta[t, h] + log_trans[h, k]
                if hbest < 0 or v > vbest:
                    vbest = v
                    hbest = h
            k = hbest
    return s


# ---------------------------------------------------------------------------------------------
# Validation
# ---------------------------------------------------------------------------------------------
def _float_array(name, x, shape, *, log_prob=False):
    """``x`` as a float array of the given shape, without NaN (and without ``+inf`` for a
    log-probability; ``-inf`` is allowed). One pass over the data in the valid case."""
    try:
        a = np.asarray(x, dtype=float)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{name}: cannot convert to a float array ({exc})") from None
    if a.shape != shape:
        raise ValueError(f"{name}: expected shape {shape}, got {a.shape}")
    ok = (a < np.inf) if log_prob else ~np.isnan(a)
    if not ok.all():
        idx = tuple(int(i) for i in np.argwhere(~ok)[0])
        what = "NaN" if np.isnan(a[idx]) else "+inf (not a log-probability)"
        raise ValueError(f"{name}: {what} at index {idx}")
    return a


def _check_T(T):
    if isinstance(T, bool) or not isinstance(T, Integral):
        raise ValueError(f"T must be an integer number of steps, got {T!r}")
    if T < 1:
        raise ValueError(f"T must be >= 1, got {T}")
    return int(T)


def _check_max_duration(D):
    if isinstance(D, bool) or not isinstance(D, Integral):
        raise ValueError(f"max_duration must be an integer number of steps, got {D!r}")
    if D < 1:
        raise ValueError(f"max_duration must be >= 1, got {D}")
    return int(D)


def _check_durations(dur_mean, dur_std, K):
    mu = np.asarray(dur_mean, dtype=float)
    if mu.ndim != 1 or (K is not None and mu.shape[0] != K):
        want = f"({K},)" if K is not None else "(K,)"
        raise ValueError(f"dur_mean: expected shape {want}, got {mu.shape}")
    K = mu.shape[0]
    mu = _float_array("dur_mean", mu, (K,))
    sd = _float_array("dur_std", dur_std, (K,))
    if not np.isfinite(mu).all():
        k = int(np.argwhere(~np.isfinite(mu))[0, 0])
        raise ValueError(f"dur_mean: must be finite, got {mu[k]!r} for component {k}")
    if not ((sd > 0) & (sd < np.inf)).all():
        k = int(np.argwhere(~((sd > 0) & (sd < np.inf)))[0, 0])
        raise ValueError(f"dur_std: must be finite and > 0, got {sd[k]!r} for component {k}")
    return np.ascontiguousarray(mu), np.ascontiguousarray(sd)


def _prepare(
    log_pi, log_trans, dur_mean, dur_std, log_obs, T, log_obs_final, max_duration, final_segment
):
    T = _check_T(T)
    lpi = np.asarray(log_pi, dtype=float)
    if lpi.ndim != 1 or lpi.shape[0] < 1:
        raise ValueError(f"log_pi: expected shape (K,) with K >= 1, got {lpi.shape}")
    K = lpi.shape[0]
    lpi = _float_array("log_pi", lpi, (K,), log_prob=True)
    ltr = _float_array("log_trans", log_trans, (K, K)).copy()
    np.fill_diagonal(ltr, -np.inf)  # HSMM: no self-transitions, whatever is passed
    ltr = _float_array("log_trans", ltr, (K, K), log_prob=True)
    mu, sd = _check_durations(dur_mean, dur_std, K)

    if log_obs is None:
        log_obs = np.zeros((0, K))
    lob = np.asarray(log_obs, dtype=float)
    if lob.ndim != 2 or lob.shape[1] != K:
        raise ValueError(f"log_obs: expected shape (t, {K}) with 0 <= t <= T, got {lob.shape}")
    t = lob.shape[0]
    if t > T:
        raise ValueError(f"log_obs: {t} observed steps but the horizon is only T = {T}")
    lob = _float_array("log_obs", lob, (t, K), log_prob=True)
    B = np.zeros((T, K))
    B[:t] = lob
    if log_obs_final is not None:
        if t == T:
            raise ValueError(
                "log_obs_final must be None when every step is observed (t == T): step T "
                "already has its observation in log_obs"
            )
        lfin = _float_array("log_obs_final", log_obs_final, (K,), log_prob=True)
        B[T - 1] = lfin

    if max_duration is None:
        D = default_max_duration(mu, sd, T)
    else:
        D = _check_max_duration(max_duration)
    if final_segment not in ("complete", "censored"):
        raise ValueError(f"final_segment must be 'complete' or 'censored', got {final_segment!r}")
    return lpi, ltr, mu, sd, B, T, D, final_segment == "censored"


# ---------------------------------------------------------------------------------------------
# Public API
# ---------------------------------------------------------------------------------------------
def hsmm_viterbi(
    log_pi,
    log_trans,
    dur_mean,
    dur_std,
    log_obs,
    T: int,
    *,
    log_obs_final=None,
    max_duration: int | None = None,
    final_segment: str = "complete",
    return_log_prob: bool = False,
):
    """Most likely component sequence ``s*`` of length ``T`` (paper eq. 2), 0-based indices.

    Parameters
    ----------
    log_pi : (K,) log initial probabilities ``log pi_k`` (used as given).
    log_trans : (K, K) ``log a_hk`` (row ``h`` = from, column ``k`` = to); the diagonal is ignored.
    dur_mean, dur_std : (K,) Gaussian duration parameters ``mu_k^D, sigma_k^D`` in steps
        (``sigma > 0``).
    log_obs : (t, K), ``0 <= t <= T``: ``log b_k(xi_l)`` of the observed steps ``l = 1..t``
        (``None`` is the same as ``t = 0``). Steps ``t+1..T-1`` are unobserved (``b~ = 1``).
    T : horizon (number of steps of ``s*``), ``>= 1``.
    log_obs_final : (K,) or None: ``log b_k(xi_T)`` of the desired final observation; must be
        None if ``t == T``.
    max_duration : ``D``, the longest segment; default :func:`default_max_duration`.
    final_segment : ``"complete"`` (default; the last segment, ending at ``T``, is weighted by
        ``p_k(d)``) or ``"censored"`` (weighted by the survival ``S_k(d)``).
    return_log_prob : also return ``log P(s*, observations)`` as in (*) of the module docstring.

    Returns
    -------
    s : (T,) int64 array; ``(s, log_prob)`` if ``return_log_prob``.

    Raises
    ------
    ValueError
        on malformed input, or if no sequence of length ``T`` has non-zero probability.
    """
    lpi, ltr, mu, sd, B, T, D, censored = _prepare(
        log_pi,
        log_trans,
        dur_mean,
        dur_std,
        log_obs,
        T,
        log_obs_final,
        max_duration,
        final_segment,
    )
    lp_t = _duration_table(mu, sd, D, False)  # (D+1, K): lp_t[d, k] = log p_k(d)
    ls_t = _duration_table(mu, sd, D, True) if censored else lp_t
    C, last, shift = _prepare_obs(B)
    if shift == -np.inf:
        bad = int(np.argwhere(np.all(B == -np.inf, axis=1))[0, 0]) + 1
        raise ValueError(f"no feasible sequence: at step {bad} every component has log b = -inf")
    delta, g = _forward(lpi, ltr, lp_t, ls_t, C, last, D)
    best = float(delta[T].max())
    if best == -np.inf:
        raise ValueError(
            f"no component sequence of length T = {T} has non-zero probability (check log_pi, "
            f"the -inf entries of log_trans and log_obs, and max_duration = {D}: with K = "
            f"{lpi.shape[0]} components and no self-transitions every segment is <= {D} steps)"
        )
    s = _backtrack(delta, g, ltr, lp_t, ls_t, last, D)
    if return_log_prob:
        return s, best + shift
    return s


def sequence_log_prob(
    s,
    log_pi,
    log_trans,
    dur_mean,
    dur_std,
    log_obs,
    *,
    log_obs_final=None,
    max_duration: int | None = None,
    final_segment: str = "complete",
) -> float:
    """Score (*) of a given sequence ``s`` (length ``T``) under the model of :func:`hsmm_viterbi`.

    Returns ``-inf`` for sequences with a segment longer than ``D`` or an impossible event.
    Plain Python/NumPy: a readable statement of the objective, for diagnostics and tests.
    """
    s = np.asarray(s)
    if s.ndim != 1 or s.shape[0] < 1 or not np.issubdtype(s.dtype, np.integer):
        raise ValueError(f"s: expected a non-empty 1-D integer array, got {s.dtype} {s.shape}")
    T = s.shape[0]
    lpi, ltr, mu, sd, B, T, D, censored = _prepare(
        log_pi,
        log_trans,
        dur_mean,
        dur_std,
        log_obs,
        T,
        log_obs_final,
        max_duration,
        final_segment,
    )
    K = lpi.shape[0]
    if (s < 0).any() or (s >= K).any():
        raise ValueError(f"s: component indices must be in 0..{K - 1}")
    lp = _duration_table(mu, sd, D, False).T
    ls = _duration_table(mu, sd, D, True).T
    segs = segments(s)
    total = float(lpi[segs[0][0]])
    for i, (k, _start, length) in enumerate(segs):
        if length > D:
            return -np.inf
        last_seg = i == len(segs) - 1
        total += float((ls if (censored and last_seg) else lp)[k, length])
        if i > 0:
            total += float(ltr[segs[i - 1][0], k])
    with np.errstate(invalid="ignore"):
        total += float(B[np.arange(T), s].sum())
    return total


def segments(s) -> list[tuple[int, int, int]]:
    """Run-length encoding of a component sequence: ``[(k, start, length), ...]``, 0-based start.

    >>> segments([2, 2, 0, 1, 1, 1])
    [(2, 0, 2), (0, 2, 1), (1, 3, 3)]
    """
    s = np.asarray(s)
    if s.ndim != 1:
        raise ValueError(f"s: expected a 1-D sequence, got shape {s.shape}")
    if s.shape[0] == 0:
        return []
    change = np.flatnonzero(s[1:] != s[:-1]) + 1
    starts = np.concatenate([[0], change])
    ends = np.concatenate([change, [s.shape[0]]])
    return [(int(s[a]), int(a), int(b - a)) for a, b in zip(starts, ends)]
